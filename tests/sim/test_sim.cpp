// sim unit tests on the 6-node fixture (tests/fixtures/graph/README.md has the layout).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>

#include "vln/core/error.hpp"
#include "vln/geom/angles.hpp"
#include "vln/graph/nav_graph.hpp"
#include "vln/sim/panorama.hpp"
#include "vln/sim/replay.hpp"
#include "vln/sim/simulator.hpp"
#include "vln/sim/teacher.hpp"

namespace {

using namespace vln::sim;
using vln::geom::deg2rad;

const std::string kFixtureDir = std::string(VLN_SOURCE_DIR) + "/tests/fixtures/graph";

class SixNode : public ::testing::Test {
 protected:
  vln::graph::NavGraphSet graphs{kFixtureDir};
  std::vector<std::string> ids(const SimState& s) {
    std::vector<std::string> out;
    for (const auto& v : s.navigableLocations) out.push_back(v.viewpointId);
    return out;
  }
};

// MatterSim src/test/main.cpp "Discrete Motion": deltas in degrees, expected (heading,
// elevation, viewIndex) after newEpisode(10 deg, 10 deg) and after each action.
TEST_F(SixNode, DiscreteMotionVectors) {
  Simulator sim(graphs, SimConfig{}, 1);
  sim.newEpisode({"six"}, {"a0"}, {deg2rad(10)}, {deg2rad(10)});
  const double deltas[][2] = {{-20, 0},  {-360, -36}, {371, -30},  {89, -10},  {90, 0},
                              {-90, 90}, {-180, 5},   {-180, -10}, {-180, -40}};
  const double expected[][3] = {{0, 0, 12},   {330, 0, 23}, {300, -30, 10}, {330, -30, 11},
                                {0, -30, 0},  {30, -30, 1}, {0, 0, 12},     {330, 30, 35},
                                {300, 0, 22}, {270, -30, 9}};
  auto check = [&](int k) {
    const SimState& s = sim.getState()[0];
    EXPECT_NEAR(s.heading, deg2rad(expected[k][0]), 1e-12) << "state " << k;
    EXPECT_NEAR(s.elevation, deg2rad(expected[k][1]), 1e-12) << "state " << k;
    EXPECT_EQ(s.viewIndex, static_cast<int>(expected[k][2])) << "state " << k;
    EXPECT_EQ(s.step, k);
  };
  check(0);
  for (int k = 0; k < 9; ++k) {
    sim.makeAction({0}, {deg2rad(deltas[k][0])}, {deg2rad(deltas[k][1])});
    check(k + 1);
  }
}

TEST_F(SixNode, NavigableLocationsFollowTheFieldOfView) {
  Simulator sim(graphs, SimConfig{}, 1);
  // At a0 facing +y: a2 at atan2(3, 4) = 36.87 deg is inside +-40 deg, a1 (90 deg) is not.
  sim.newEpisode({"six"}, {"a0"}, {0.0}, {0.0});
  const SimState& s = sim.getState()[0];
  EXPECT_EQ(s.scanId, "six");
  EXPECT_EQ(s.location.viewpointId, "a0");
  EXPECT_EQ(s.location.ix, 0u);
  EXPECT_EQ(s.location.z, 1.5);
  ASSERT_EQ(ids(s), (std::vector<std::string>{"a0", "a2"}));
  const Viewpoint& a2 = s.navigableLocations[1];
  EXPECT_EQ(a2.ix, 2u);
  EXPECT_EQ(a2.x, 3.0);
  EXPECT_EQ(a2.y, 4.0);
  EXPECT_NEAR(a2.rel_heading, std::atan2(3.0, 4.0), 1e-6);
  EXPECT_EQ(a2.rel_elevation, 0.0);
  EXPECT_EQ(a2.rel_distance, 5.0);
  EXPECT_EQ(s.navigableLocations[0].rel_heading, 0.0);
  // Facing +x (90 deg): a1 straight ahead, a2 at -53 deg is out of view.
  sim.newEpisode({"six"}, {"a0"}, {deg2rad(90)}, {0.0});
  ASSERT_EQ(ids(sim.getState()[0]), (std::vector<std::string>{"a0", "a1"}));
  EXPECT_NEAR(sim.getState()[0].navigableLocations[1].rel_heading, 0.0, 1e-7);
  // Looking down 30 deg changes rel_elevation (relative to the camera), not visibility.
  sim.newEpisode({"six"}, {"a0"}, {deg2rad(90)}, {deg2rad(-30)});
  EXPECT_EQ(sim.getState()[0].viewIndex, 3);
  EXPECT_NEAR(sim.getState()[0].navigableLocations[1].rel_elevation, deg2rad(30), 1e-15);
}

TEST_F(SixNode, VerticalAndExcludedNeighboursAreNeverNavigable) {
  Simulator sim(graphs, SimConfig{}, 1);
  for (int view = 0; view < 36; ++view) {
    const double h = vln::geom::view_heading(view), e = vln::geom::view_elevation(view);
    sim.newEpisode({"six"}, {"a2"}, {h}, {e});
    for (const auto& v : sim.getState()[0].navigableLocations) EXPECT_NE(v.viewpointId, "a4");
    sim.newEpisode({"six"}, {"a4"}, {h}, {e});
    EXPECT_EQ(sim.getState()[0].navigableLocations.size(), 1u);  // a2 is straight below
    sim.newEpisode({"six"}, {"a1"}, {h}, {e});
    for (const auto& v : sim.getState()[0].navigableLocations) EXPECT_NE(v.viewpointId, "a5");
  }
}

TEST_F(SixNode, SortedByAngularDistance) {
  SimConfig wide;
  wide.vfov = deg2rad(100);  // half horizontal FOV = 66.7 deg
  Simulator sim(graphs, wide, 1);
  // At a1: a0 lies at heading 270 deg, a2 at 0 deg.
  sim.newEpisode({"six"}, {"a1"}, {deg2rad(330)}, {0.0});  // a0 at -60, a2 at +30
  EXPECT_EQ(ids(sim.getState()[0]), (std::vector<std::string>{"a1", "a2", "a0"}));
  EXPECT_NEAR(sim.getState()[0].navigableLocations[1].rel_heading, deg2rad(30), 1e-6);
  EXPECT_NEAR(sim.getState()[0].navigableLocations[2].rel_heading, deg2rad(-60), 1e-6);
  sim.newEpisode({"six"}, {"a1"}, {deg2rad(300)}, {0.0});  // a0 at -30, a2 at +60
  EXPECT_EQ(ids(sim.getState()[0]), (std::vector<std::string>{"a1", "a0", "a2"}));
}

TEST_F(SixNode, MoveThenTurn) {
  Simulator sim(graphs, SimConfig{}, 1);
  sim.newEpisode({"six"}, {"a0"}, {0.0}, {0.0});
  sim.makeAction({1}, {1.0}, {0.0});  // a2 was index 1 for the old heading
  const SimState& s = sim.getState()[0];
  EXPECT_EQ(s.location.viewpointId, "a2");
  EXPECT_EQ(s.location.rel_heading, 0.0);
  EXPECT_EQ(s.location.rel_distance, 0.0);
  EXPECT_EQ(s.step, 1);
  EXPECT_EQ(s.viewIndex, 13);
  // At a2 facing 30 deg: a3 (270 deg) and a1 (180 deg) and a0 (216.9 deg) are behind.
  EXPECT_EQ(ids(s), (std::vector<std::string>{"a2"}));
  EXPECT_EQ(sim.location_index(0), 2u);
  EXPECT_EQ(sim.navigable(0).size(), 1u);
}

TEST_F(SixNode, InvalidActionChangesNothing) {
  Simulator sim(graphs, SimConfig{}, 2);
  sim.newEpisode({"six", "six"}, {"a0", "a0"}, {0.0, deg2rad(90)}, {0.0, 0.0});
  try {
    sim.makeAction({1, 2}, {0.0, 0.0}, {0.0, 0.0});
    FAIL() << "no error";
  } catch (const vln::DataError& e) {
    EXPECT_EQ(e.record(), "environment 1 of 2");
    EXPECT_EQ(e.field(), "index");
    EXPECT_NE(std::string(e.what()).find("invalid action index 2"), std::string::npos);
  }
  EXPECT_EQ(sim.getState()[0].location.viewpointId, "a0");  // env 0 did not move either
  EXPECT_EQ(sim.getState()[0].step, 0);
  EXPECT_EQ(sim.getState()[1].step, 0);
  EXPECT_THROW(sim.makeAction(0, -1, 0.0, 0.0), vln::DataError);
  EXPECT_THROW(sim.makeAction({0}, {0.0}, {0.0}), vln::DataError);  // wrong batch size
  sim.makeAction(1, 1, 0.0, 0.0);  // single-env helper: only env 1 moves
  EXPECT_EQ(sim.getState()[1].location.viewpointId, "a1");
  EXPECT_EQ(sim.getState()[0].step, 0);
}

TEST_F(SixNode, NewEpisodeRejectsBadStarts) {
  Simulator sim(graphs, SimConfig{}, 1);
  EXPECT_THROW(sim.newEpisode({"six"}, {"a5"}, {0.0}, {0.0}), vln::DataError);  // excluded
  EXPECT_THROW(sim.newEpisode({"six"}, {"zz"}, {0.0}, {0.0}), vln::DataError);
  EXPECT_THROW(sim.newEpisode({"seven"}, {"a0"}, {0.0}, {0.0}), vln::DataError);
  EXPECT_THROW(sim.newEpisode({"six"}, {"a0"}, {NAN}, {0.0}), vln::DataError);
  Simulator fresh(graphs, SimConfig{}, 1);
  EXPECT_THROW(fresh.makeAction({0}, {0.0}, {0.0}), vln::DataError);  // no episode yet
}

TEST_F(SixNode, ContinuousModeAddsAnglesAndClampsElevation) {
  SimConfig cfg;
  cfg.discretized = false;
  Simulator sim(graphs, cfg, 1);
  sim.newEpisode({"six"}, {"a0"}, {-0.1}, {2.0});
  EXPECT_NEAR(sim.getState()[0].heading, vln::geom::kTwoPi - 0.1, 1e-15);
  EXPECT_EQ(sim.getState()[0].elevation, 0.94);
  sim.makeAction({0}, {0.25}, {-5.0});
  EXPECT_NEAR(sim.getState()[0].heading, 0.15, 1e-12);
  EXPECT_EQ(sim.getState()[0].elevation, -0.94);
  EXPECT_EQ(ids(sim.getState()[0]), (std::vector<std::string>{"a0", "a2"}));
}

TEST_F(SixNode, TeacherTurnsThenMoves) {
  Simulator sim(graphs, SimConfig{}, 1);
  const auto& g = graphs.scan("six");
  sim.newEpisode({"six"}, {"a0"}, {0.0}, {0.0});
  // Goal a3: next hop a2 at +36.9 deg -> turn right, then it is at +6.9 deg -> forward.
  auto t = teacher_action(g, sim.getState()[0], "a3");
  EXPECT_EQ(t.action, LowLevelAction::Right);
  EXPECT_EQ(t.tuple, (ActionTuple{0, 1, 0}));
  sim.makeAction({0}, {1.0}, {0.0});
  t = teacher_action(g, sim.getState()[0], "a3");
  EXPECT_EQ(t.action, LowLevelAction::Forward);
  EXPECT_EQ(t.tuple, (ActionTuple{1, 0, 0}));
  // Looking down with the next hop out of view: first back to the horizon.
  sim.newEpisode({"six"}, {"a0"}, {deg2rad(180)}, {deg2rad(-30)});
  EXPECT_EQ(teacher_action(g, sim.getState()[0], "a1").action, LowLevelAction::Up);
  // At the horizon facing 180 deg, a1 lies at heading 90 deg: 90 deg counter-clockwise -> Left.
  sim.newEpisode({"six"}, {"a0"}, {deg2rad(180)}, {0.0});
  EXPECT_EQ(teacher_action(g, sim.getState()[0], "a1").action, LowLevelAction::Left);
  sim.newEpisode({"six"}, {"a0"}, {deg2rad(300)}, {0.0});  // 300 -> 90: 150 deg clockwise
  EXPECT_EQ(teacher_action(g, sim.getState()[0], "a1").action, LowLevelAction::Right);
  sim.newEpisode({"six"}, {"a3"}, {0.0}, {0.0});
  EXPECT_EQ(teacher_action(g, sim.getState()[0], "a3").action, LowLevelAction::Stop);
  EXPECT_THROW(teacher_action(g, sim.getState()[0], "a5"), vln::DataError);  // unreachable
  EXPECT_EQ(action_tuple(LowLevelAction::Down), (ActionTuple{0, 0, -1}));
  EXPECT_EQ(action_tuple(LowLevelAction::Left), (ActionTuple{0, -1, 0}));
  EXPECT_EQ(action_tuple(LowLevelAction::Stop), (ActionTuple{0, 0, 0}));
}

TEST_F(SixNode, PanoramaCandidatesAndExecutors) {
  auto cache = std::make_shared<NavigableCache>(graphs, SimConfig{});
  PanoramaCache pano(cache);
  // From a0: a2 is first seen in view 0 (row -30 deg), a1 in view 2; best views are on the
  // horizon row: a2 from view 13 (30 deg), a1 from view 15 (90 deg).
  auto c = pano.candidates("six", 0, 12);
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(c[0].viewpointId, "a2");
  EXPECT_EQ(c[0].pointId, 13);
  EXPECT_EQ(c[0].idx, 1);
  EXPECT_NEAR(c[0].heading, std::atan2(3.0, 4.0), 1e-6);
  EXPECT_NEAR(c[0].elevation, 0.0, 1e-15);
  EXPECT_EQ(c[0].distance, 5.0);
  EXPECT_EQ(c[1].viewpointId, "a1");
  EXPECT_EQ(c[1].pointId, 15);
  EXPECT_NEAR(c[1].heading, deg2rad(90), 1e-6);
  // Relative to an agent looking at view 27 (heading 90 deg, up): a1 straight ahead.
  auto r = pano.candidates("six", 0, 27);
  EXPECT_NEAR(r[1].heading, 0.0, 1e-6);
  EXPECT_NEAR(r[0].heading, std::atan2(3.0, 4.0) - deg2rad(90), 1e-6);
  EXPECT_EQ(&pano.absolute("six", 0), &pano.absolute("six", 0));  // cached

  EXPECT_EQ(envdrop_actions(27, 13, 1), (std::vector<ActionTuple>{{0, 0, -1},
                                                                  {0, 1, 0},
                                                                  {0, 1, 0},
                                                                  {0, 1, 0},
                                                                  {0, 1, 0},
                                                                  {0, 1, 0},
                                                                  {0, 1, 0},
                                                                  {0, 1, 0},
                                                                  {0, 1, 0},
                                                                  {0, 1, 0},
                                                                  {0, 1, 0},
                                                                  {1, 0, 0}}));
  EXPECT_EQ(speaker_follower_actions(27, 13, 1),
            (std::vector<ActionTuple>{{0, -1, 0}, {0, -1, 0}, {0, 0, -1}, {1, 0, 0}}));
  EXPECT_EQ(speaker_follower_actions(0, 6, 2).size(), 7u);  // 180 deg: -6 steps (left)
  EXPECT_EQ(speaker_follower_actions(0, 6, 2)[0], (ActionTuple{0, -1, 0}));

  // Executing them lands on the candidate.
  Simulator sim(cache, 1);
  for (const auto& cand : c) {
    for (int variant = 0; variant < 2; ++variant) {
      sim.newEpisode({"six"}, {"a0"}, {deg2rad(90)}, {deg2rad(30)});
      auto steps = variant == 0 ? envdrop_actions(27, cand.pointId, cand.idx)
                                : speaker_follower_actions(27, cand.pointId, cand.idx);
      for (const auto& a : steps) sim.makeAction({a.index}, {a.heading}, {a.elevation});
      EXPECT_EQ(sim.getState()[0].location.viewpointId, cand.viewpointId);
      EXPECT_EQ(sim.getState()[0].viewIndex, cand.pointId);
    }
  }
  auto sf = speaker_follower_panorama(cache->scan("six"), 0, 12);
  ASSERT_EQ(sf.size(), 2u);
  EXPECT_EQ(sf[0].viewpointId, "a2");  // |36.9 deg| < |90 deg|
  EXPECT_EQ(sf[0].absViewIndex, 13);
  EXPECT_NEAR(sf[0].rel_heading, std::atan2(3.0, 4.0), 1e-6);
  EXPECT_EQ(sf[1].absViewIndex, 15);
}

TEST_F(SixNode, ReplayRecordsStatesAndErrors) {
  auto cache = std::make_shared<NavigableCache>(graphs, SimConfig{});
  nlohmann::json input = nlohmann::json::parse(R"([
    {"scanId": "six", "viewpointId": "a0", "heading": 0.0, "elevation": 0.0,
     "actions": [[1, 0, 0], [5, 0, 0], [0, -1, 0]]}])");
  auto out = replay_episodes(cache, input, "input.json");
  ASSERT_EQ(out.size(), 1u);
  const auto& states = out[0]["states"];
  ASSERT_EQ(states.size(), 4u);
  EXPECT_EQ(states[0]["navigableLocations"].size(), 2u);
  EXPECT_EQ(states[1]["location"]["viewpointId"], "a2");
  EXPECT_EQ(states[1]["step"], 1);
  EXPECT_TRUE(states[2].contains("error"));
  EXPECT_EQ(states[2]["step"], 1);  // unchanged
  EXPECT_EQ(states[3]["viewIndex"], 23);
  EXPECT_EQ(out[0]["actions"].size(), 3u);  // input fields kept

  auto error_of = [&](const char* text) -> std::string {
    try {
      replay_episodes(cache, nlohmann::json::parse(text), "in.json");
    } catch (const vln::DataError& e) {
      return e.record() + "|" + e.field();
    }
    return "no error";
  };
  EXPECT_EQ(error_of(R"([{"scanId":"six","viewpointId":"a0","heading":0,"elevation":0,
                         "actions":[[1,0]]}])"),
            "entry 0|actions[0]");
  EXPECT_EQ(error_of(R"([{"scanId":"six","viewpointId":"a0","heading":"x","elevation":0,
                         "actions":[]}])"),
            "entry 0|heading");
  EXPECT_EQ(error_of(R"([{"scanId":"six","viewpointId":"a0","heading":0,"elevation":0,
                         "actions":[]}, {"scanId":"six","viewpointId":"a9","heading":0,
                         "elevation":0,"actions":[]}])"),
            "entry 1|viewpointId");
  EXPECT_EQ(error_of(R"([{"scanId":"six","heading":0,"elevation":0,"actions":[]}])"),
            "entry 0|viewpointId");
}

// MatterSim reads each record's own unobstructed list: b0 -> b1 is navigable, b1 -> b0 is not
// (fixtures/graph/asym), and the self-loop at b2 never lists b2 beside the stay entry.
TEST(IrregularEdges, SimulatorIsDirectedAsMatterSim) {
  vln::graph::NavGraphSet asym(std::string(VLN_SOURCE_DIR) + "/tests/fixtures/graph/asym");
  Simulator sim(asym, SimConfig{}, 1);
  auto navigable_ids = [&] {
    std::vector<std::string> out;
    for (const auto& v : sim.getState()[0].navigableLocations) out.push_back(v.viewpointId);
    return out;
  };
  sim.newEpisode({"asym"}, {"b0"}, {deg2rad(90)}, {0.0});  // facing +x, toward b1
  EXPECT_EQ(navigable_ids(), (std::vector<std::string>{"b0", "b1"}));
  sim.makeAction({1}, {0.0}, {0.0});
  EXPECT_EQ(sim.getState()[0].location.viewpointId, "b1");
  sim.newEpisode({"asym"}, {"b1"}, {deg2rad(270)}, {0.0});  // facing -x, toward b0
  EXPECT_EQ(navigable_ids(), (std::vector<std::string>{"b1"}));
  for (int heading = 0; heading < 360; heading += 30) {
    sim.newEpisode({"asym"}, {"b2"}, {deg2rad(heading)}, {0.0});
    auto ids = navigable_ids();
    EXPECT_EQ(std::count(ids.begin(), ids.end(), "b2"), 1) << heading;
  }
}

TEST_F(SixNode, ReplayRefusesActionIndicesBeyondInt) {
  auto cache = std::make_shared<NavigableCache>(graphs, SimConfig{});
  // 2^32 used to be truncated to 0 (a valid "stay" action); 2^31 and -2^31-1 do not fit either.
  for (const char* index : {"4294967296", "2147483648", "-2147483649", "18446744073709551615"}) {
    const std::string text = std::string(R"([{"scanId":"six","viewpointId":"a0","heading":0,)") +
                             R"("elevation":0,"actions":[[1,0,0],[)" + index + ",0,0]]}]";
    try {
      replay_episodes(cache, nlohmann::json::parse(text), "in.json");
      ADD_FAILURE() << "index " << index << " accepted";
    } catch (const vln::DataError& e) {
      EXPECT_EQ(e.file(), "in.json");
      EXPECT_EQ(e.record(), "entry 0");
      EXPECT_EQ(e.field(), "actions[1][0]");
      EXPECT_NE(std::string(e.what()).find(index), std::string::npos) << e.what();
    }
  }
  // In range but not a navigable location: recorded as a rejected action, as before.
  auto out = replay_episodes(
      cache, nlohmann::json::parse(R"([{"scanId":"six","viewpointId":"a0","heading":0,"elevation":0,
                                 "actions":[[2147483647,0,0],[-1,0,0]]}])"),
      "in.json");
  EXPECT_TRUE(out[0]["states"][1].contains("error"));
  EXPECT_TRUE(out[0]["states"][2].contains("error"));
}

}  // namespace
