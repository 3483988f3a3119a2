// sim tests on the real Matterport3D graphs and R2R val_unseen (../shared/data).
#include <gtest/gtest.h>

#include "../common/shared_data.hpp"

#include <algorithm>
#include <cstdint>
#include <vector>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <string>

#include "vln/core/io.hpp"
#include "vln/core/rng.hpp"
#include "vln/sim/panorama.hpp"
#include "vln/sim/simulator.hpp"
#include "vln/sim/teacher.hpp"

namespace {

using namespace vln::sim;

const std::string kData = vln::test::kSharedData;
const std::string kConnectivity = vln::test::kSharedConnectivity;

// Digest 1.5 (computed): with +-40 deg windows every graph neighbour is visible from at least
// one of the 12 headings; per heading 0.92 movable neighbours on average, 38% offer none.
TEST(RealSim, EveryNeighbourIsVisibleFromSomeHeading) {
  REQUIRE_SHARED_DATA();
  vln::graph::NavGraphSet graphs(kConnectivity);
  NavigableCache cache(graphs, SimConfig{});
  std::size_t headings = 0, movable = 0, none = 0;
  for (const auto& scan : graphs.scans()) {
    const NavigableTable& table = cache.scan(scan);
    const auto& g = table.graph();
    for (std::size_t ix = 0; ix < g.size(); ++ix) {
      if (!g.included(ix)) continue;
      std::set<std::uint32_t> seen;
      for (int view = 12; view < 24; ++view) {
        const NavigableSpan nav = table.view(ix, view);
        ASSERT_EQ(nav[0].ix, ix);
        for (std::size_t k = 1; k < nav.size(); ++k) seen.insert(nav[k].ix);
        ++headings;
        movable += nav.size() - 1;
        none += nav.size() == 1 ? 1 : 0;
        for (std::size_t k = 2; k < nav.size(); ++k) {  // sorted by angular distance
          auto key = [](const NavigableEntry& e) {
            return std::sqrt(e.rel_heading * e.rel_heading + e.rel_elevation * e.rel_elevation);
          };
          ASSERT_LE(key(nav[k - 1]), key(nav[k]));
        }
      }
      const auto& nb = g.neighbors(ix);
      EXPECT_EQ(seen, std::set<std::uint32_t>(nb.begin(), nb.end())) << scan << " " << g.id(ix);
    }
  }
  EXPECT_NEAR(static_cast<double>(movable) / headings, 0.92, 0.005);
  EXPECT_NEAR(static_cast<double>(none) / headings, 0.38, 0.005);
}

// Execute every panoramic candidate of every included viewpoint of 30 scans, from a start view
// that varies with the viewpoint, with both executors: it must land exactly on the candidate.
TEST(RealSim, PanoramaExecutorsLandOnTheCandidate) {
  REQUIRE_SHARED_DATA();
  vln::graph::NavGraphSet graphs(kConnectivity);
  auto cache = std::make_shared<NavigableCache>(graphs, SimConfig{});
  PanoramaCache pano(cache);
  Simulator sim(cache, 1);
  std::size_t executed = 0;
  for (std::size_t s = 0; s < graphs.scans().size(); s += 3) {
    const std::string& scan = graphs.scans()[s];
    const auto& g = graphs.scan(scan);
    for (std::size_t ix = 0; ix < g.size(); ++ix) {
      if (!g.included(ix)) continue;
      const int start_view = static_cast<int>((ix * 7) % 36);
      const auto candidates = pano.candidates(scan, ix, start_view);
      EXPECT_EQ(candidates.size(), g.neighbors(ix).size()) << scan << " " << g.id(ix);
      for (const auto& c : candidates) {
        EXPECT_EQ(cache->scan(scan).view(ix, c.pointId)[c.idx].ix, c.ix);
        EXPECT_NEAR(c.heading + (start_view % 12) * vln::geom::deg2rad(30), c.normalized_heading,
                    1e-12);
        for (int variant = 0; variant < 2; ++variant) {
          sim.newEpisode(0, scan, g.id(ix), vln::geom::view_heading(start_view),
                         vln::geom::view_elevation(start_view));
          ASSERT_EQ(sim.view_index(0), start_view);
          const auto steps = variant == 0 ? envdrop_actions(start_view, c.pointId, c.idx)
                                          : speaker_follower_actions(start_view, c.pointId, c.idx);
          for (std::size_t k = 0; k + 1 < steps.size(); ++k) {
            sim.makeAction(0, steps[k].index, steps[k].heading, steps[k].elevation);
            ASSERT_EQ(sim.location_index(0), ix);  // turning never moves
          }
          ASSERT_EQ(sim.view_index(0), c.pointId);
          ASSERT_EQ(sim.state(0).navigableLocations.at(c.idx).viewpointId, c.viewpointId);
          sim.makeAction(0, steps.back().index, 0.0, 0.0);
          EXPECT_EQ(sim.state(0).location.viewpointId, c.viewpointId);
          ++executed;
        }
      }
    }
  }
  EXPECT_GT(executed, 5000u);
}

// Follow the Seq2Seq teacher from every val_unseen start (R2R heading, elevation 0). Executing
// the teacher's own tuple (i, 0, 0) reaches every goal. Seq2Seq executes "forward" as
// navigable index 1, which is not always the next hop: that loops on exactly 6 paths.
TEST(RealSim, TeacherReachesEveryValUnseenGoal) {
  REQUIRE_SHARED_DATA();
  const std::string split = kData + "/r2r/R2R_val_unseen.json";
  if (!vln::io::exists(split)) GTEST_SKIP() << split << " not found";
  vln::graph::NavGraphSet graphs(kConnectivity);
  auto cache = std::make_shared<NavigableCache>(graphs, SimConfig{});
  Simulator sim(cache, 1);
  const nlohmann::json paths = vln::io::read_json(split);
  for (int seq2seq_forward = 0; seq2seq_forward < 2; ++seq2seq_forward) {
    int max_steps = 0;
    std::vector<std::int64_t> missed;
    for (const auto& item : paths) {
      const std::string scan = item.at("scan").get<std::string>();
      const auto& path = item.at("path");
      const auto& g = graphs.scan(scan);
      const std::size_t goal = g.index_or_throw(path.back().get<std::string>());
      sim.newEpisode(0, scan, path.front().get<std::string>(), item.at("heading").get<double>(),
                     0.0);
      int steps = 0;
      for (; steps < 100; ++steps) {
        const TeacherAction t = teacher_action(g, sim.state(0), goal);
        if (t.action == LowLevelAction::Stop) break;
        const ActionTuple a = seq2seq_forward ? action_tuple(t.action) : t.tuple;
        sim.makeAction(0, a.index, a.heading, a.elevation);
      }
      if (sim.state(0).location.ix != goal) {
        missed.push_back(item.at("path_id").get<std::int64_t>());
        continue;
      }
      max_steps = std::max(max_steps, steps);
    }
    std::sort(missed.begin(), missed.end());
    if (seq2seq_forward) {
      EXPECT_EQ(missed, (std::vector<std::int64_t>{2068, 2668, 4272, 4613, 5869, 6994}));
    } else {
      EXPECT_TRUE(missed.empty()) << missed.size() << " goals missed";
      EXPECT_LE(max_steps, 60);
      RecordProperty("max_teacher_steps", max_steps);
    }
  }
}

// Batch N gives exactly the states of N batch-1 simulators.
TEST(RealSim, BatchEqualsSingle) {
  REQUIRE_SHARED_DATA();
  vln::graph::NavGraphSet graphs(kConnectivity);
  auto cache = std::make_shared<NavigableCache>(graphs, SimConfig{});
  const std::size_t n = 16;
  Simulator batch(cache, n);
  std::vector<Simulator> singles;
  for (std::size_t i = 0; i < n; ++i) singles.emplace_back(cache, 1);
  vln::Rng rng(7);
  std::vector<std::string> scans, vps;
  std::vector<double> headings, elevations;
  for (std::size_t i = 0; i < n; ++i) {
    const std::string& scan = graphs.scans()[(i * 5) % graphs.scans().size()];
    const auto& g = graphs.scan(scan);
    std::size_t ix = static_cast<std::size_t>(rng.uniform_int(0, static_cast<int>(g.size()) - 1));
    while (!g.included(ix)) ix = (ix + 1) % g.size();
    scans.push_back(scan);
    vps.push_back(g.id(ix));
    headings.push_back(rng.uniform(-10, 10));
    elevations.push_back(rng.uniform(-1, 1));
    singles[i].newEpisode({scan}, {g.id(ix)}, {headings[i]}, {elevations[i]});
  }
  batch.newEpisode(scans, vps, headings, elevations);
  auto same = [](const SimState& a, const SimState& b) {
    if (a.scanId != b.scanId || a.step != b.step || a.viewIndex != b.viewIndex ||
        a.heading != b.heading || a.elevation != b.elevation ||
        a.location.viewpointId != b.location.viewpointId ||
        a.navigableLocations.size() != b.navigableLocations.size())
      return false;
    for (std::size_t k = 0; k < a.navigableLocations.size(); ++k) {
      const auto &x = a.navigableLocations[k], &y = b.navigableLocations[k];
      if (x.viewpointId != y.viewpointId || x.ix != y.ix || x.x != y.x || x.y != y.y ||
          x.z != y.z || x.rel_heading != y.rel_heading || x.rel_elevation != y.rel_elevation ||
          x.rel_distance != y.rel_distance)
        return false;
    }
    return true;
  };
  for (int step = 0; step < 300; ++step) {
    std::vector<int> index(n);
    std::vector<double> dh(n), de(n);
    for (std::size_t i = 0; i < n; ++i) {
      const int count = static_cast<int>(batch.navigable(i).size());
      index[i] = static_cast<int>(rng.uniform_int(0, count - 1));
      dh[i] = static_cast<double>(rng.uniform_int(-1, 1));
      de[i] = static_cast<double>(rng.uniform_int(-1, 1));
      singles[i].makeAction({index[i]}, {dh[i]}, {de[i]});
    }
    batch.makeAction(index, dh, de);
    for (std::size_t i = 0; i < n; ++i)
      ASSERT_TRUE(same(batch.getState()[i], singles[i].getState()[0])) << "step " << step;
  }
}

}  // namespace
