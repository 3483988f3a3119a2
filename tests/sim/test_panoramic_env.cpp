// PanoramicEnv (EnvDrop's panoramic action space) on the `line` fixture world
// (tests/fixtures/eval/README.md) and the six-node graph, and (suites *R2R*) on the real graphs.
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "../common/shared_data.hpp"
#include "vln/core/error.hpp"
#include "vln/core/rng.hpp"
#include "vln/data/dataset.hpp"
#include "vln/data/episode.hpp"
#include "vln/data/features.hpp"
#include "vln/geom/angles.hpp"
#include "vln/graph/nav_graph.hpp"
#include "vln/sim/panoramic_env.hpp"

namespace {

using namespace vln::sim;
using vln::geom::deg2rad;

const std::string kWorld = std::string(VLN_SOURCE_DIR) + "/tests/fixtures/eval/world";
const std::string kGraphFixtures = std::string(VLN_SOURCE_DIR) + "/tests/fixtures/graph";

vln::data::Episode make_episode(const std::string& scan, std::vector<std::string> path,
                                double heading, const std::string& id = "t_0") {
  vln::data::Episode e;
  e.instr_id = id;
  e.scan = scan;
  e.path = std::move(path);
  e.heading = heading;
  return e;
}

// Caches over one connectivity directory.
struct World {
  explicit World(const std::string& dir)
      : graphs(dir),
        panorama(std::make_shared<PanoramaCache>(
            std::make_shared<NavigableCache>(graphs, SimConfig{}))) {}
  vln::graph::NavGraphSet graphs;
  std::shared_ptr<const PanoramaCache> panorama;
};

std::vector<std::string> viewpoints(const std::vector<vln::data::TrajectoryPoint>& t) {
  std::vector<std::string> out;
  for (const auto& p : t) out.push_back(p.viewpoint);
  return out;
}

TEST(AngleFeature, InterleavedSinCosTiled32Times) {
  const AngleFeature f = angle_feature(0.5, -0.3);
  const float expected[4] = {static_cast<float>(std::sin(0.5)), static_cast<float>(std::cos(0.5)),
                             static_cast<float>(std::sin(-0.3)),
                             static_cast<float>(std::cos(-0.3))};
  for (int k = 0; k < kAngleFeatureSize; ++k) EXPECT_EQ(f[k], expected[k % 4]) << k;
  EXPECT_FLOAT_EQ(f[0], 0.47942554f);
  EXPECT_FLOAT_EQ(f[127], 0.95533649f);
  float buffer[kAngleFeatureSize];
  angle_feature(0.5, -0.3, buffer);
  EXPECT_TRUE(std::equal(f.begin(), f.end(), buffer));
}

TEST(AngleFeature, PointAngleFeaturesAreRelativeToTheAgentsView) {
  // Agent at view 13 (heading 30 deg, horizon): view 13 is straight ahead, view 0 is 30 deg to
  // the left and looking down, view 25 looks up straight ahead, view 19 is behind (180 deg).
  const float* table = point_angle_features(13);
  auto row = [&](int view) { return table + view * kAngleFeatureSize; };
  EXPECT_NEAR(row(13)[0], 0.0f, 1e-7);
  EXPECT_FLOAT_EQ(row(13)[1], 1.0f);
  EXPECT_FLOAT_EQ(row(13)[2], 0.0f);
  EXPECT_FLOAT_EQ(row(13)[3], 1.0f);
  EXPECT_FLOAT_EQ(row(0)[0], -0.5f);
  EXPECT_FLOAT_EQ(row(0)[1], std::sqrt(3.0f) / 2);
  EXPECT_FLOAT_EQ(row(0)[2], -0.5f);
  EXPECT_FLOAT_EQ(row(25)[2], 0.5f);
  EXPECT_FLOAT_EQ(row(19)[1], -1.0f);
  EXPECT_FLOAT_EQ(row(19)[127], 1.0f);  // cos(elevation 0)
  // Same heading step, another row: the base heading depends on viewIndex % 12 only.
  EXPECT_TRUE(std::equal(table, table + 36 * kAngleFeatureSize, point_angle_features(1)));
  EXPECT_FALSE(std::equal(table, table + 36 * kAngleFeatureSize, point_angle_features(2)));
}

// vpB (2, 0) on the line world: E (2, 2) at 0 deg, C (4, 0) at 90 deg, A (0, 0) at 270 deg. The
// sweep from view 0 meets E in view 0, C in view 2 and A in view 8 (+-40 deg windows); each is
// best seen from the horizon row, straight ahead: views 12, 15, 21.
TEST(PanoramicEnv, CandidatesInDiscoveryOrderWithRelativeHeadings) {
  World w(kWorld + "/connectivity");
  PanoramicEnv env(w.panorama, nullptr, 1);
  const auto episode = make_episode("line", {"vpB", "vpD"}, deg2rad(30));
  env.reset({&episode});
  const PanoramicObservation& o = env.observation(0);
  EXPECT_EQ(o.viewpoint, "vpB");
  EXPECT_EQ(o.view_index, 13);
  EXPECT_EQ(o.features, nullptr);
  ASSERT_EQ(o.candidates.size(), 3u);
  const char* ids[] = {"vpE", "vpC", "vpA"};
  const int points[] = {12, 15, 21};
  const double absolute[] = {0, 90, 270};
  for (int k = 0; k < 3; ++k) {
    const PanoramaCandidate& c = o.candidates[k];
    SCOPED_TRACE(ids[k]);
    EXPECT_EQ(c.viewpointId, ids[k]);
    EXPECT_EQ(c.pointId, points[k]);
    EXPECT_EQ(c.idx, 1);
    EXPECT_NEAR(c.normalized_heading, deg2rad(absolute[k]), 1e-6);
    EXPECT_NEAR(c.heading, deg2rad(absolute[k] - 30), 1e-6);  // not wrapped: A at +240 deg
    EXPECT_NEAR(c.elevation, 0.0, 1e-12);
    EXPECT_NEAR(c.angular_distance, 0.0, 1e-6);
    EXPECT_NEAR(c.distance, 2.0, 1e-6);
  }
  EXPECT_EQ(o.teacher, 1);  // C is the next hop toward D
  EXPECT_DOUBLE_EQ(o.distance_to_goal, 4.0);
}

// Episode 2_0 of the fixture world (E -> B -> C, heading 180 deg) acted out by the teacher: the
// executor turns right 9 times at B (EnvDrop always turns right; the shorter way is 3 left) and
// every low-level action appends a trajectory entry; STOP appends nothing.
TEST(PanoramicEnv, TeacherThroughTheExecutorRecordsEveryLowLevelAction) {
  World w(kWorld + "/connectivity");
  PanoramicEnv env(w.panorama, nullptr, 1);
  const auto episode = make_episode("line", {"vpE", "vpB", "vpC"}, deg2rad(180));
  env.reset({&episode});
  EXPECT_EQ(env.observation(0).view_index, 18);
  EXPECT_EQ(env.teacher_choices(), (std::vector<int>{0}));
  env.step({0});
  EXPECT_EQ(env.observation(0).viewpoint, "vpB");
  EXPECT_EQ(env.observation(0).view_index, 18);
  EXPECT_EQ(env.observation(0).teacher, 1);
  EXPECT_NEAR(env.observation(0).candidates[0].heading, deg2rad(-180), 1e-6);
  env.step(env.teacher_choices());
  EXPECT_EQ(env.observation(0).viewpoint, "vpC");
  EXPECT_EQ(env.observation(0).view_index, 15);
  EXPECT_EQ(env.observation(0).teacher, 2);  // at the goal: STOP = candidates.size()
  EXPECT_EQ(env.observation(0).candidates.size(), 2u);
  EXPECT_FALSE(env.ended(0));
  env.step(env.teacher_choices());
  EXPECT_TRUE(env.ended(0));
  EXPECT_EQ(env.teacher_choices(), (std::vector<int>{-1}));
  env.step({-1});  // no-op once ended

  const auto t = env.trajectory(0);
  ASSERT_EQ(t.size(), 12u);  // start, move to B, 9 right turns, move to C
  EXPECT_EQ(t[0].viewpoint, "vpE");
  EXPECT_EQ(t[0].heading, env.state(0).trajectory[0].heading);
  EXPECT_NEAR(t[0].heading, deg2rad(180), 1e-12);
  EXPECT_EQ(t[1].viewpoint, "vpB");
  for (int k = 2; k <= 10; ++k) {
    EXPECT_EQ(t[k].viewpoint, "vpB") << k;
    EXPECT_NEAR(t[k].heading, std::fmod(deg2rad(180 + 30.0 * (k - 1)), 2 * vln::geom::kPi), 1e-9)
        << k;
    EXPECT_EQ(t[k].elevation, 0.0);
  }
  EXPECT_EQ(t[11].viewpoint, "vpC");
  EXPECT_NEAR(t[11].heading, deg2rad(90), 1e-12);
}

// Looking up at B (view 27, heading 90 deg): going to C (pointId 15) is one look down, no turn,
// then the move; the agent ends at C facing view 15.
TEST(PanoramicEnv, ExecutorAdjustsTheRowFirstAndEndsFacingPointId) {
  World w(kWorld + "/connectivity");
  PanoramicEnv env(w.panorama, nullptr, 1);
  const auto episode = make_episode("line", {"vpB", "vpD"}, 0.0);
  env.reset({&episode});
  PanoramicState up = env.state(0);
  up.view_index = 27;
  env.set_state(0, up);
  EXPECT_EQ(env.observation(0).view_index, 27);
  EXPECT_NEAR(env.observation(0).elevation, deg2rad(30), 1e-12);
  EXPECT_NEAR(env.observation(0).candidates[1].heading, 0.0, 1e-6);  // C straight ahead
  env.step({1});
  const auto t = env.trajectory(0);
  ASSERT_EQ(t.size(), 3u);
  EXPECT_EQ(t[1].viewpoint, "vpB");
  EXPECT_EQ(t[1].elevation, 0.0);
  EXPECT_EQ(t[2].viewpoint, "vpC");
  EXPECT_EQ(env.observation(0).view_index, 15);
}

// Every candidate of every viewpoint of both fixture graphs from four start views: the agent ends
// on the candidate facing its pointId after exactly envdrop_actions' actions.
TEST(PanoramicEnv, ExecutorLandsOnEveryFixtureCandidate) {
  for (const std::string& dir : {kWorld + "/connectivity", kGraphFixtures}) {
    World w(dir);
    PanoramicEnv env(w.panorama, nullptr, 1);
    const std::string scan = w.graphs.scans().front();
    const auto& g = w.graphs.scan(scan);
    std::size_t executed = 0;
    for (std::size_t ix = 0; ix < g.size(); ++ix) {
      if (!g.included(ix)) continue;
      const auto episode = make_episode(scan, {g.id(ix), g.id(ix)}, 0.0);
      env.reset({&episode});
      PanoramicState start = env.state(0);
      for (int view : {0, 13, 27, 35}) {
        start.view_index = view;
        env.set_state(0, start);
        const auto candidates = env.observation(0).candidates;
        for (std::size_t k = 0; k < candidates.size(); ++k) {
          env.set_state(0, start);
          env.step({static_cast<int>(k)});
          SCOPED_TRACE(g.id(ix) + " view " + std::to_string(view) + " -> " +
                       candidates[k].viewpointId);
          EXPECT_EQ(env.observation(0).viewpoint, candidates[k].viewpointId);
          EXPECT_EQ(env.observation(0).view_index, candidates[k].pointId);
          EXPECT_EQ(env.state(0).trajectory.size(),
                    2 + envdrop_actions(view, candidates[k].pointId, candidates[k].idx).size() - 1);
          ++executed;
        }
      }
    }
    EXPECT_GT(executed, 10u) << dir;
  }
}

TEST(PanoramicEnv, CandidateAndViewFeatureRows) {
  World w(kWorld + "/connectivity");
  const auto& g = w.graphs.scan("line");
  vln::data::FeatureStore store(2);
  for (std::size_t ix = 0; ix < g.size(); ++ix) {
    std::vector<float> views(36 * 2);
    for (int v = 0; v < 36; ++v) {
      views[2 * v] = static_cast<float>(100 * ix + v);
      views[2 * v + 1] = -views[2 * v];
    }
    store.add("line", g.id(ix), views.data());
  }
  PanoramicEnv env(w.panorama, &store, 1);
  const auto episode = make_episode("line", {"vpB", "vpD"}, deg2rad(30));
  env.reset({&episode});
  const PanoramicObservation& o = env.observation(0);
  ASSERT_NE(o.features, nullptr);
  EXPECT_EQ(o.features[0], 100.0f);  // vpB is record 1
  ASSERT_EQ(env.candidate_feature_dim(), 130);
  std::vector<float> rows(4 * 130, -7.0f);
  env.candidate_features(0, rows.data());
  for (int k = 0; k < 3; ++k) {
    const PanoramaCandidate& c = o.candidates[k];
    EXPECT_EQ(rows[k * 130], 100.0f + c.pointId) << k;
    EXPECT_EQ(rows[k * 130 + 1], -(100.0f + c.pointId)) << k;
    const AngleFeature a = angle_feature(c.heading, c.elevation);
    EXPECT_TRUE(std::equal(a.begin(), a.end(), rows.begin() + k * 130 + 2)) << k;
  }
  for (int d = 0; d < 130; ++d) EXPECT_EQ(rows[3 * 130 + d], 0.0f) << d;  // STOP
  std::vector<float> no_stop(4 * 130, -7.0f);
  env.candidate_features(0, no_stop.data(), false);
  EXPECT_EQ(no_stop[3 * 130], -7.0f);

  std::vector<float> views(36 * 130);
  env.view_features(0, views.data());
  EXPECT_EQ(views[20 * 130], 120.0f);
  EXPECT_TRUE(std::equal(views.begin() + 20 * 130 + 2, views.begin() + 21 * 130,
                         point_angle_features(13) + 20 * kAngleFeatureSize));

  // No-vision mode: rows are the 128 angle values only.
  PanoramicEnv blind(w.panorama, nullptr, 1);
  blind.reset({&episode});
  EXPECT_EQ(blind.candidate_feature_dim(), 128);
  std::vector<float> angles(4 * 128);
  blind.candidate_features(0, angles.data());
  EXPECT_TRUE(std::equal(angles.begin() + 128, angles.begin() + 256, rows.begin() + 132));
}

// Branch at B (teacher says C), try A, restore and follow the teacher: the continuation equals
// the uninterrupted run, also when restored into another agent slot.
TEST(PanoramicEnv, StateCopyRestoreGivesIdenticalContinuations) {
  World w(kWorld + "/connectivity");
  const auto episode = make_episode("line", {"vpA", "vpB", "vpC", "vpD"}, deg2rad(90), "1_0");
  const auto other = make_episode("line", {"vpE", "vpB", "vpC"}, deg2rad(180), "2_0");
  PanoramicEnv straight(w.panorama, nullptr, 1);
  straight.reset({&episode});
  while (!straight.ended(0)) straight.step(straight.teacher_choices());

  PanoramicEnv env(w.panorama, nullptr, 2);
  env.reset({&episode, &other});
  env.step({0, -1});  // A -> B
  const PanoramicState at_b = env.state(0);
  env.step({2, -1});  // B -> A (wrong way)
  EXPECT_EQ(env.observation(0).viewpoint, "vpA");
  env.set_state(0, at_b);
  env.set_state(1, at_b);
  EXPECT_EQ(env.observation(1).viewpoint, "vpB");
  EXPECT_EQ(&env.episode(1), &episode);
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(env.observation(i).teacher, 1);
    while (!env.ended(i)) {
      std::vector<int> choice = {-1, -1};
      choice[i] = env.observation(i).teacher;
      env.step(choice);
    }
    EXPECT_EQ(viewpoints(env.trajectory(i)), viewpoints(straight.trajectory(0)));
    EXPECT_EQ(env.state(i).trajectory.size(), straight.state(0).trajectory.size());
    for (std::size_t k = 0; k < env.state(i).trajectory.size(); ++k)
      EXPECT_EQ(env.state(i).trajectory[k].heading, straight.state(0).trajectory[k].heading);
    EXPECT_EQ(env.observation(i).view_index, straight.observation(0).view_index);
  }
}

TEST(PanoramicEnv, BadEpisodesAndFeaturesAreDataErrors) {
  World w(kWorld + "/connectivity");
  PanoramicEnv env(w.panorama, nullptr, 1);
  const auto excluded_goal = make_episode("line", {"vpA", "vpX"}, 0.0);
  EXPECT_THROW(env.reset({&excluded_goal}), vln::DataError);
  const auto unknown = make_episode("line", {"vpA", "nowhere"}, 0.0);
  EXPECT_THROW(env.reset({&unknown}), vln::DataError);
  vln::data::FeatureStore empty(2);
  PanoramicEnv seeing(w.panorama, &empty, 1);
  const auto fine = make_episode("line", {"vpA", "vpB"}, 0.0);
  EXPECT_THROW(seeing.reset({&fine}), vln::DataError);
  // Two agents, one choice; a move after STOP; an index past STOP: bugs, not data errors.
  env.reset({&fine});
  EXPECT_THROW(env.step({0, 0}), vln::InternalError);
  EXPECT_THROW(env.step({2}), vln::InternalError);
  env.step({1});
  EXPECT_THROW(env.step({0}), vln::InternalError);

  // asym: b1 -> b0 is not navigable, yet the undirected shortest path goes straight there.
  World asym(kGraphFixtures + "/asym");
  PanoramicEnv asym_env(asym.panorama, nullptr, 1);
  const auto back = make_episode("asym", {"b1", "b0"}, 0.0);
  try {
    asym_env.reset({&back});
    ADD_FAILURE() << "no error";
  } catch (const vln::DataError& e) {
    EXPECT_EQ(e.field(), "unobstructed");
    EXPECT_NE(std::string(e.what()).find("b0"), std::string::npos) << e.what();
  }
}

// ---- real graphs -----------------------------------------------------------------------------

struct RealCandidate {
  std::string viewpointId;
  int pointId = 0, idx = 0;
  double normalized_heading = 0, elevation = 0, distance = 0;
};

// EnvDrop's make_candidate sweep written against the Simulator API (newEpisode at heading 0,
// elevation radians(-30); right turns, looking up at each row end), with a Python dict's order.
std::vector<RealCandidate> envdrop_sweep(Simulator& sim, const std::string& scan,
                                         const std::string& viewpoint) {
  std::vector<RealCandidate> found;
  std::map<std::string, std::size_t> slot;
  for (int ix = 0; ix < 36; ++ix) {
    if (ix == 0)
      sim.newEpisode(0, scan, viewpoint, 0.0, 30.0 * (vln::geom::kPi / 180.0) * -1.0);
    else
      sim.makeAction(0, 0, 1.0, ix % 12 == 0 ? 1.0 : 0.0);
    const SimState& state = sim.state(0);
    EXPECT_EQ(state.viewIndex, ix);
    for (std::size_t j = 1; j < state.navigableLocations.size(); ++j) {
      const Viewpoint& loc = state.navigableLocations[j];
      const double distance =
          std::sqrt(loc.rel_heading * loc.rel_heading + loc.rel_elevation * loc.rel_elevation);
      auto it = slot.find(loc.viewpointId);
      if (it != slot.end() && !(distance < found[it->second].distance)) continue;
      if (it == slot.end()) {
        it = slot.emplace(loc.viewpointId, found.size()).first;
        found.emplace_back();
      }
      found[it->second] = {loc.viewpointId,
                           ix,
                           static_cast<int>(j),
                           state.heading + loc.rel_heading,
                           state.elevation + loc.rel_elevation,
                           distance};
    }
  }
  return found;
}

// Every included viewpoint of every 4th scan: the environment's candidates equal the sweep above,
// field by field and in order, and relative headings follow the cached form.
TEST(PanoramicEnvR2R, CandidatesEqualTheSimulatorSweepOnRealGraphs) {
  REQUIRE_SHARED_DATA();
  World w(vln::test::kSharedConnectivity);
  Simulator sim(w.panorama->navigable_ptr(), 1);
  PanoramicEnv env(w.panorama, nullptr, 1);
  std::size_t compared = 0;
  for (std::size_t s = 0; s < w.graphs.scans().size(); s += 4) {
    const std::string& scan = w.graphs.scans()[s];
    const auto& g = w.graphs.scan(scan);
    for (std::size_t ix = 0; ix < g.size(); ++ix) {
      if (!g.included(ix)) continue;
      const auto expected = envdrop_sweep(sim, scan, g.id(ix));
      const int view = static_cast<int>((ix * 11) % 36);
      const auto episode = make_episode(scan, {g.id(ix), g.id(ix)}, 0.0);
      env.reset({&episode});
      PanoramicState state = env.state(0);
      state.view_index = view;
      env.set_state(0, state);
      const auto& got = env.observation(0).candidates;
      ASSERT_EQ(got.size(), expected.size()) << scan << " " << g.id(ix);
      for (std::size_t k = 0; k < got.size(); ++k) {
        SCOPED_TRACE(scan + " " + g.id(ix) + " candidate " + std::to_string(k));
        EXPECT_EQ(got[k].viewpointId, expected[k].viewpointId);
        EXPECT_EQ(got[k].pointId, expected[k].pointId);
        EXPECT_EQ(got[k].idx, expected[k].idx);
        EXPECT_EQ(got[k].normalized_heading, expected[k].normalized_heading);
        EXPECT_EQ(got[k].heading,
                  expected[k].normalized_heading - (view % 12) * (30.0 * (vln::geom::kPi / 180.0)));
        EXPECT_EQ(got[k].elevation, expected[k].elevation);
        EXPECT_EQ(got[k].angular_distance, expected[k].distance);
        ++compared;
      }
    }
  }
  EXPECT_GT(compared, 8000u);
}

// val_unseen, batches of 50, teacher only: every agent stops at its goal after exactly the
// shortest path's hops, each move along a graph edge; a batch equals the same agents one by one.
TEST(PanoramicEnvR2R, TeacherReachesEveryValUnseenGoalAndBatchEqualsSingle) {
  REQUIRE_SHARED_DATA();
  vln::data::Dataset dataset(vln::test::kSharedR2R, vln::test::kSharedConnectivity);
  const auto episodes = dataset.load_episodes("val_unseen");
  World w(vln::test::kSharedConnectivity);
  PanoramicEnv batch(w.panorama, nullptr, 50), single(w.panorama, nullptr, 1);
  std::size_t reached = 0;
  for (std::size_t first = 0; first < episodes.size(); first += 50) {
    std::vector<const vln::data::Episode*> group;
    for (std::size_t e = first; e < std::min(first + 50, episodes.size()); ++e)
      group.push_back(&episodes[e]);
    batch.reset(group);
    for (int t = 0; t < 20; ++t) batch.step(batch.teacher_choices());
    for (std::size_t i = 0; i < group.size(); ++i) {
      const auto& g = batch.graph(i);
      const auto hops = g.shortest_path(g.index_or_throw(group[i]->path.front()),
                                        g.index_or_throw(group[i]->path.back()));
      ASSERT_TRUE(batch.ended(i)) << group[i]->instr_id;
      EXPECT_EQ(batch.observation(i).distance_to_goal, 0.0);
      std::size_t moves = 0;
      const auto& t = batch.state(i).trajectory;
      for (std::size_t k = 1; k < t.size(); ++k)
        if (t[k].ix != t[k - 1].ix) {
          EXPECT_TRUE(g.adjacent(t[k].ix, t[k - 1].ix));
          ++moves;
        }
      EXPECT_EQ(moves + 1, hops.size()) << group[i]->instr_id;
      reached += batch.observation(i).viewpoint == group[i]->path.back();
      if (i % 10 == 0) {
        single.reset({group[i]});
        while (!single.ended(0)) single.step(single.teacher_choices());
        EXPECT_EQ(viewpoints(single.trajectory(0)), viewpoints(batch.trajectory(i)));
      }
    }
  }
  EXPECT_EQ(reached, episodes.size());
}

// val_seen: save the state after a random number of teacher moves, wander off with random
// candidates, restore and finish with the teacher: identical to the uninterrupted teacher.
TEST(PanoramicEnvR2R, RestoredStatesContinueIdentically) {
  REQUIRE_SHARED_DATA();
  vln::data::Dataset dataset(vln::test::kSharedR2R, vln::test::kSharedConnectivity);
  const auto episodes = dataset.load_episodes("val_seen");
  World w(vln::test::kSharedConnectivity);
  PanoramicEnv reference(w.panorama, nullptr, 1), env(w.panorama, nullptr, 1);
  vln::Rng rng(7);
  for (std::size_t e = 0; e < episodes.size(); e += 13) {
    reference.reset({&episodes[e]});
    while (!reference.ended(0)) reference.step(reference.teacher_choices());
    env.reset({&episodes[e]});
    const int keep = static_cast<int>(rng.uniform_int(0, 3));
    for (int t = 0; t < keep && !env.ended(0); ++t) env.step(env.teacher_choices());
    if (env.ended(0)) continue;
    const PanoramicState saved = env.state(0);
    for (int t = 0; t < 3; ++t) {
      const int n = static_cast<int>(env.observation(0).candidates.size());
      if (n > 0) env.step({static_cast<int>(rng.uniform_int(0, n - 1))});
    }
    env.set_state(0, saved);
    while (!env.ended(0)) env.step(env.teacher_choices());
    const auto a = env.trajectory(0), b = reference.trajectory(0);
    ASSERT_EQ(a.size(), b.size()) << episodes[e].instr_id;
    for (std::size_t k = 0; k < a.size(); ++k) {
      EXPECT_EQ(a[k].viewpoint, b[k].viewpoint);
      EXPECT_EQ(a[k].heading, b[k].heading);
      EXPECT_EQ(a[k].elevation, b[k].elevation);
    }
  }
}

}  // namespace
