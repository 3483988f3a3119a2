// SpeakerFollowerEnv (SF's panoramic action space) on the `line` fixture world
// (tests/fixtures/eval/README.md): A-B-C-D-F along +x (heading 90 deg), E north of B.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "vln/data/episode.hpp"
#include "vln/data/features.hpp"
#include "vln/geom/angles.hpp"
#include "vln/graph/nav_graph.hpp"
#include "vln/sim/speaker_follower_env.hpp"

namespace {

using namespace vln::sim;
using vln::geom::deg2rad;

const std::string kConnectivity =
    std::string(VLN_SOURCE_DIR) + "/tests/fixtures/eval/world/connectivity";

vln::data::Episode make_episode(std::vector<std::string> path, double heading) {
  vln::data::Episode e;
  e.instr_id = "t_0";
  e.scan = "line";
  e.path = std::move(path);
  e.heading = heading;
  return e;
}

struct World {
  World() : graphs(kConnectivity), cache(std::make_shared<NavigableCache>(graphs, SimConfig{})) {}
  vln::graph::NavGraphSet graphs;
  std::shared_ptr<const NavigableCache> cache;
};

// Four blocks of 32: sin h, cos h, sin e, cos e.
void expect_blocks(const float* row, double heading, double elevation) {
  const double values[4] = {std::sin(heading), std::cos(heading), std::sin(elevation),
                            std::cos(elevation)};
  for (int k = 0; k < kSfLocEmbeddingSize; ++k)
    ASSERT_EQ(row[k], static_cast<float>(values[k / 32])) << "dimension " << k;
}

std::vector<std::string> viewpoints(const std::vector<vln::data::TrajectoryPoint>& t) {
  std::vector<std::string> out;
  for (const auto& p : t) out.push_back(p.viewpoint);
  return out;
}

TEST(SfLocEmbedding, FourBlocksOf32) {
  float row[kSfLocEmbeddingSize];
  sf_loc_embedding(deg2rad(-30), deg2rad(30), row);
  expect_blocks(row, deg2rad(-30), deg2rad(30));
  EXPECT_FLOAT_EQ(row[0], -0.5f);
  EXPECT_FLOAT_EQ(row[31], -0.5f);
  EXPECT_FLOAT_EQ(row[64], 0.5f);
  EXPECT_FLOAT_EQ(row[127], static_cast<float>(std::sqrt(3.0) / 2));
}

TEST(SfLocEmbedding, ViewHeadingIsRelativeModulo12AndElevationAbsolute) {
  float row[kSfLocEmbeddingSize];
  sf_view_loc_embedding(20, 13, row);  // heading step 8 vs 1: +210 deg, middle row
  expect_blocks(row, deg2rad(210), 0.0);
  sf_view_loc_embedding(2, 13, row);  // heading step 2 vs 1: +30 deg, looking down
  expect_blocks(row, deg2rad(30), deg2rad(-30));
  sf_view_loc_embedding(24, 35, row);  // step 0 vs 11: +30 deg, looking up
  expect_blocks(row, deg2rad(30), deg2rad(30));
}

// At B facing 30 deg (view 13): E at -30 deg, C at +60 deg, A at +240 = -120 deg; sorted by
// |rel_heading| after STOP.
TEST(SpeakerFollowerEnv, StopFirstThenCandidatesSortedByAbsoluteRelativeHeading) {
  World w;
  SpeakerFollowerEnv env(w.cache, nullptr, 1);
  const auto episode = make_episode({"vpB", "vpD"}, deg2rad(30));
  env.reset({&episode});
  const SfObservation& o = env.observation(0);
  EXPECT_EQ(o.viewpoint, "vpB");
  EXPECT_EQ(o.view_index, 13);
  ASSERT_EQ(o.action_count(), 4);
  const char* ids[] = {"vpE", "vpC", "vpA"};
  const int views[] = {12, 15, 21};
  const double headings[] = {-30, 60, -120};
  for (int k = 0; k < 3; ++k) {
    SCOPED_TRACE(ids[k]);
    EXPECT_EQ(o.candidates[k].viewpointId, ids[k]);
    EXPECT_EQ(o.candidates[k].absViewIndex, views[k]);
    EXPECT_NEAR(o.candidates[k].rel_heading, deg2rad(headings[k]), 1e-6);
    EXPECT_NEAR(o.candidates[k].rel_elevation, 0.0, 1e-6);
  }
  EXPECT_EQ(o.teacher, 2);  // C (candidate 1) is the next hop toward D
  EXPECT_DOUBLE_EQ(o.distance_to_goal, 4.0);
}

TEST(SpeakerFollowerEnv, PanoramaAndActionRows) {
  World w;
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
  SpeakerFollowerEnv env(w.cache, &store, 1);
  const auto episode = make_episode({"vpB", "vpD"}, deg2rad(30));
  env.reset({&episode});
  ASSERT_EQ(env.embedding_dim(), 130);
  const float base = 100.0f * static_cast<float>(g.index_or_throw("vpB"));

  std::vector<float> panorama(36 * 130);
  env.panorama_features(0, panorama.data());
  EXPECT_EQ(panorama[20 * 130], base + 20);
  EXPECT_EQ(panorama[20 * 130 + 1], -(base + 20));
  expect_blocks(panorama.data() + 20 * 130 + 2, deg2rad(210), 0.0);
  expect_blocks(panorama.data() + 1 * 130 + 2, 0.0, deg2rad(-30));  // the agent's heading

  std::vector<float> actions(4 * 130, -7.0f);
  env.action_embeddings(0, actions.data());
  for (int d = 0; d < 130; ++d) EXPECT_EQ(actions[d], 0.0f) << d;  // STOP
  const SfObservation& o = env.observation(0);
  for (int k = 0; k < 3; ++k) {
    const float* row = actions.data() + (k + 1) * 130;
    EXPECT_EQ(row[0], base + static_cast<float>(o.candidates[k].absViewIndex)) << k;
    expect_blocks(row + 2, o.candidates[k].rel_heading, o.candidates[k].rel_elevation);
  }

  // No-vision mode: rows are the 128 loc values only.
  SpeakerFollowerEnv blind(w.cache, nullptr, 1);
  blind.reset({&episode});
  EXPECT_EQ(blind.embedding_dim(), 128);
  std::vector<float> loc(4 * 128);
  blind.action_embeddings(0, loc.data());
  EXPECT_TRUE(std::equal(loc.begin() + 128, loc.begin() + 256, actions.begin() + 132));
}

// At B facing 30 deg, going to A (view 21, heading step 9): SF turns the short way, 4 left
// (EnvDrop would turn 8 right), then moves; every low-level action is recorded.
TEST(SpeakerFollowerEnv, ExecutorTurnsTheShortWayAndRecordsEveryAction) {
  World w;
  SpeakerFollowerEnv env(w.cache, nullptr, 1);
  const auto episode = make_episode({"vpB", "vpD"}, deg2rad(30));
  env.reset({&episode});
  env.step({3});  // vpA
  const auto t = env.trajectory(0);
  ASSERT_EQ(t.size(), 6u);
  for (int k = 1; k <= 4; ++k) {
    EXPECT_EQ(t[k].viewpoint, "vpB") << k;
    EXPECT_NEAR(vln::geom::wrap_to_pi(t[k].heading - deg2rad(30 - 30.0 * k)), 0.0, 1e-9) << k;
  }
  EXPECT_EQ(t[5].viewpoint, "vpA");
  EXPECT_EQ(env.observation(0).view_index, 21);
  EXPECT_FALSE(env.ended(0));
}

// Episode 1 (A B C D) facing +x: the teacher walks the path straight ahead, then STOP (0).
TEST(SpeakerFollowerEnv, TeacherWalksTheShortestPathAndStops) {
  World w;
  SpeakerFollowerEnv env(w.cache, nullptr, 2);
  const auto first = make_episode({"vpA", "vpB", "vpC", "vpD"}, deg2rad(90));
  const auto second = make_episode({"vpE", "vpB", "vpC"}, deg2rad(180));
  env.reset({&first, &second});
  for (int step = 0; step < 10 && !(env.ended(0) && env.ended(1)); ++step)
    env.step(env.teacher_actions());
  ASSERT_TRUE(env.ended(0));
  ASSERT_TRUE(env.ended(1));
  EXPECT_EQ(env.teacher_actions(), (std::vector<int>{-1, -1}));
  EXPECT_EQ(viewpoints(env.trajectory(0)),
            (std::vector<std::string>{"vpA", "vpB", "vpC", "vpD"}));  // no turns on a line
  // E -> B straight ahead (heading 180), then 3 left turns to face C (90 deg), then the move.
  EXPECT_EQ(viewpoints(env.trajectory(1)),
            (std::vector<std::string>{"vpE", "vpB", "vpB", "vpB", "vpB", "vpC"}));
  EXPECT_NEAR(env.trajectory(1).back().heading, deg2rad(90), 1e-9);
  EXPECT_EQ(env.observation(1).viewpoint, "vpC");
  EXPECT_EQ(env.observation(1).teacher, kSfStop);
}

// A saved agent state set on another agent (or back on the same one) continues exactly as the
// original: same observation, same teacher, same trajectory after the same actions.
TEST(SpeakerFollowerEnv, SetStateBranchesAnAgent) {
  World w;
  SpeakerFollowerEnv env(w.cache, nullptr, 2);
  const auto episode = make_episode({"vpB", "vpD"}, deg2rad(30));
  env.reset({&episode, &episode});
  env.step(0, 3);  // agent 0 to vpA; agent 1 stays at the start
  const SfAgentState saved = env.state(0);
  EXPECT_EQ(saved.ix, env.observation(0).ix);
  EXPECT_EQ(saved.view_index, 21);
  env.set_state(1, saved);
  EXPECT_EQ(env.observation(1).viewpoint, "vpA");
  EXPECT_EQ(env.observation(1).view_index, env.observation(0).view_index);
  EXPECT_EQ(env.observation(1).action_count(), env.observation(0).action_count());
  EXPECT_EQ(env.observation(1).teacher, env.observation(0).teacher);
  const int back = env.observation(0).teacher;
  env.step({back, back});
  EXPECT_EQ(viewpoints(env.trajectory(1)), viewpoints(env.trajectory(0)));
  EXPECT_EQ(env.trajectory(1).back().heading, env.trajectory(0).back().heading);
  // Back on agent 0: the branch is undone; a STOP ends only the agent it is given to.
  env.set_state(0, saved);
  EXPECT_EQ(env.trajectory(0).size(), saved.trajectory.size());
  EXPECT_EQ(env.observation(0).viewpoint, "vpA");
  env.step(0, kSfStop);
  EXPECT_TRUE(env.ended(0));
  EXPECT_FALSE(env.ended(1));
  EXPECT_EQ(viewpoints(env.trajectory(saved)), viewpoints(env.trajectory(0)));
}

}  // namespace
