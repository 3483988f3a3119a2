// The follower's searches (beam, state-factored; reference digest 5.5) on the tiny synthetic
// world, after a short teacher-forced training so that the policy is not uniform: beam K = 1 is
// greedy, candidate scores are the routes' teacher-forced log-probabilities, the state-factored
// search expands each world state at most once, and the decoding reaches the results file name.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <set>
#include <string>
#include <vector>

#include "../common/tiny_world.hpp"
#include "vln/agents/agent.hpp"
#include "vln/agents/registry.hpp"
#include "vln/agents/speaker_follower/follower_agent.hpp"
#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/data/dataset.hpp"
#include "vln/decode/decode.hpp"
#include "vln/train/trainer.hpp"

namespace fs = std::filesystem;
using namespace vln;

namespace {

recipe::Recipe make_recipe(std::vector<std::string> extra = {}) {
  std::vector<std::string> sets = {"data.dir=\"" + vln::test::tiny_world() + "\"",
                                   "data.features=synthetic",
                                   "agent.kind=follower",
                                   "model.word_embedding=16",
                                   "model.hidden=24",
                                   "train.batch_size=8",
                                   "train.max_episode_len=6",
                                   "tokenizer.min_count=1",
                                   "model.dropout=0",
                                   "train.lr=0.005",
                                   "train.feedback=teacher"};
  sets.insert(sets.end(), extra.begin(), extra.end());
  return recipe::parse_recipe(nlohmann::json::object(), "test", sets);
}

// One workspace and a follower trained for a few teacher-forced steps, shared by the tests.
struct Trained {
  std::unique_ptr<agents::Workspace> ws;
  std::unique_ptr<agents::FollowerAgent> agent;
  std::vector<data::Episode> val;
};
Trained* g_trained = nullptr;

class FollowerSearch : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    g_trained = new Trained;
    g_trained->ws = std::make_unique<agents::Workspace>(make_recipe());
    g_trained->agent = std::make_unique<agents::FollowerAgent>(*g_trained->ws, torch::kCPU);
    auto& agent = *g_trained->agent;
    const auto& train = g_trained->ws->train_episodes;
    for (int it = 0; it < 30; ++it) {
      std::vector<const data::Episode*> batch;
      for (std::size_t k = 0; k < 8; ++k) batch.push_back(&train[(it * 8 + k) % train.size()]);
      agent.optimizer().zero_grad();
      agent.train_step(batch, false).total.backward();
      agent.optimizer().step();
    }
    g_trained->val = data::Dataset(vln::test::tiny_world()).load_episodes("val_seen");
  }
  static void TearDownTestSuite() {
    delete g_trained;
    g_trained = nullptr;
  }

  static agents::FollowerAgent& agent() { return *g_trained->agent; }
  // Batches of at most the recipe's batch size over the val_seen split (the first `limit`).
  static std::vector<std::vector<const data::Episode*>> val_batches(std::size_t limit = 1000) {
    std::vector<std::vector<const data::Episode*>> out;
    const auto& val = g_trained->val;
    for (std::size_t i = 0; i < val.size() && i < limit; ++i) {
      if (i % 8 == 0) out.emplace_back();
      out.back().push_back(&val[i]);
    }
    return out;
  }
};

// An independent re-scoring: the model run on a one-agent environment that is forced to take
// `actions`; returns the sum of the log-softmax of the forced actions and the trajectory.
std::pair<double, std::vector<data::TrajectoryPoint>> forced_score(
    agents::FollowerAgent& agent, const agents::Workspace& ws, const data::Episode& episode,
    const std::vector<int>& actions) {
  torch::NoGradGuard no_grad;
  agent.model()->eval();
  sim::SpeakerFollowerEnv env(ws.nav_cache, ws.features.get(), 1);
  env.reset({&episode});
  auto [tokens, lengths] = models::pad_tokens({agent.encode(episode.instruction)});
  auto encoded = agent.model()->encoder->forward(tokens, lengths);
  auto h = encoded.h0, c = encoded.c0;
  const std::int64_t dim = env.embedding_dim();
  auto u = torch::zeros({1, dim});
  double score = 0;
  for (int action : actions) {
    const int count = env.observation(0).action_count();
    auto panorama = torch::empty({1, 36, dim});
    auto rows = torch::empty({1, count, dim});
    env.panorama_features(0, panorama.data_ptr<float>());
    env.action_embeddings(0, rows.data_ptr<float>());
    auto step = agent.model()->decoder->forward(
        u, panorama, rows, torch::zeros({1, count}, torch::kBool), h, c, encoded);
    score += torch::log_softmax(step.logits, 1)[0][action].item<double>();
    h = step.h;
    c = step.c;
    u = rows[0][action].unsqueeze(0);
    env.step({action});
  }
  return {score, env.trajectory(0)};
}

// The physical traversal starts at the episode's start, moves along graph edges (or stays) and
// ends where the route ends.
void expect_a_walk_to_the_route_end(const graph::ScanGraph& g, const data::Episode& episode,
                                    const agents::RouteCandidate& r) {
  const auto walk = r.physical_trajectory();
  ASSERT_FALSE(walk.empty());
  EXPECT_EQ(walk.front().viewpoint, episode.path.front());
  EXPECT_EQ(walk.back().viewpoint, r.trajectory.back().viewpoint);
  for (std::size_t k = 1; k < walk.size(); ++k) {
    const auto a = g.index_or_throw(walk[k - 1].viewpoint);
    const auto b = g.index_or_throw(walk[k].viewpoint);
    EXPECT_TRUE(a == b || g.adjacent(a, b)) << walk[k - 1].viewpoint << " " << walk[k].viewpoint;
  }
}

bool same_trajectory(const std::vector<data::TrajectoryPoint>& a,
                     const std::vector<data::TrajectoryPoint>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t k = 0; k < a.size(); ++k)
    if (a[k].viewpoint != b[k].viewpoint || a[k].heading != b[k].heading ||
        a[k].elevation != b[k].elevation)
      return false;
  return true;
}

}  // namespace

// Beam search of width 1 keeps the argmax extension at every step: the greedy rollout.
TEST_F(FollowerSearch, BeamOfOneIsGreedy) {
  int compared = 0, moved = 0;
  for (const auto& batch : val_batches()) {
    const auto greedy = agent().decode(batch, agents::DecodeOptions{"greedy", 1});
    const auto beam = agent().decode(batch, agents::DecodeOptions{"beam", 1});
    ASSERT_EQ(beam.size(), batch.size());
    for (std::size_t i = 0; i < batch.size(); ++i) {
      EXPECT_EQ(beam[i].instr_id, greedy[i].instr_id);
      EXPECT_TRUE(same_trajectory(beam[i].trajectory, greedy[i].trajectory)) << beam[i].instr_id;
      ++compared;
      moved += greedy[i].trajectory.size() > 1;
    }
  }
  EXPECT_GE(compared, 8);
  EXPECT_GT(moved, 0) << "the trained policy should move somewhere";
}

// Candidates are sorted by s_F, and s_F is the sum of the log-probs of the route's actions as a
// rollout forced to take them computes it; the trajectory and route are that rollout's.
TEST_F(FollowerSearch, CandidateScoresAreForcedRolloutLogProbsSortedDescending) {
  for (const std::string mode : {"beam", "state_factored"}) {
    SCOPED_TRACE(mode);
    const auto batch = val_batches(8).front();
    const auto routes = agent().candidates(batch, agents::DecodeOptions{mode, 4});
    ASSERT_EQ(routes.size(), batch.size());
    int checked = 0;
    for (std::size_t i = 0; i < batch.size(); ++i) {
      ASSERT_GE(routes[i].size(), 1u);
      for (std::size_t k = 0; k < routes[i].size(); ++k) {
        const auto& r = routes[i][k];
        if (k > 0) {
          EXPECT_GE(routes[i][k - 1].score, r.score);
        }
        EXPECT_LT(r.score, 0.0);
        ASSERT_FALSE(r.actions.empty());
        EXPECT_EQ(r.stopped, r.actions.back() == sim::kSfStop);
        EXPECT_LE(r.actions.size(), 6u);  // train.max_episode_len decisions
        if (!r.stopped) {
          EXPECT_EQ(r.actions.size(), 6u);  // completed at the step limit
        }
        const auto [score, trajectory] =
            forced_score(agent(), *g_trained->ws, *batch[i], r.actions);
        EXPECT_NEAR(r.score, score, 1e-4);
        EXPECT_TRUE(same_trajectory(r.trajectory, trajectory));
        EXPECT_EQ(r.route.front(), batch[i]->path.front());
        EXPECT_EQ(r.route.back(), r.trajectory.back().viewpoint);
        EXPECT_EQ(r.route.size(), r.actions.size() + 1 - (r.stopped ? 1 : 0));
        EXPECT_DOUBLE_EQ(r.start_heading, r.trajectory.front().heading);
        expect_a_walk_to_the_route_end(g_trained->ws->graphs->scan(batch[i]->scan), *batch[i], r);
        ++checked;
      }
    }
    EXPECT_GT(checked, static_cast<int>(batch.size()));  // more than one route per episode
  }
}

// The state-factored search holds one hypothesis per (viewpoint, heading, elevation): no state is
// expanded twice and no two completed routes end in the same state the same way. Its physical
// traversal moves along graph edges and ends where the route ends.
TEST_F(FollowerSearch, StateFactoredSearchExpandsEachStateOnce) {
  const auto& graphs = *g_trained->ws->graphs;
  for (const auto& batch : val_batches(16)) {
    agents::SearchTrace trace;
    const auto routes =
        agent().candidates(batch, agents::DecodeOptions{"state_factored", 6}, &trace);
    ASSERT_EQ(trace.expanded.size(), batch.size());
    for (std::size_t i = 0; i < batch.size(); ++i) {
      const auto& expanded = trace.expanded[i];
      EXPECT_GT(expanded.size(), 1u);
      const std::set<std::pair<std::uint32_t, int>> distinct(expanded.begin(), expanded.end());
      EXPECT_EQ(distinct.size(), expanded.size()) << batch[i]->instr_id;
      std::set<std::pair<std::string, bool>> endings;
      const auto& g = graphs.scan(batch[i]->scan);
      for (const auto& r : routes[i]) {
        const auto& last = r.trajectory.back();
        EXPECT_TRUE(endings
                        .insert({last.viewpoint + "/" + std::to_string(last.heading) + "/" +
                                     std::to_string(last.elevation),
                                 r.stopped})
                        .second);
        expect_a_walk_to_the_route_end(g, *batch[i], r);
      }
    }
  }
}

// A wider beam finds a best route that scores at least as well as the width-1 (greedy) one here
// (to 1e-5: the rows are batched differently, so float sums differ in the last bits).
// (Not a theorem of beam search for every episode; it holds on this world and policy, so a search
// that lost its best hypotheses would fail it.)
TEST_F(FollowerSearch, WiderBeamScoresAtLeastAsWell) {
  for (const std::string mode : {"beam", "state_factored"}) {
    SCOPED_TRACE(mode);
    double better = 0;
    for (const auto& batch : val_batches()) {
      const auto one = agent().candidates(batch, agents::DecodeOptions{"beam", 1});
      const auto wide = agent().candidates(batch, agents::DecodeOptions{mode, 5});
      for (std::size_t i = 0; i < batch.size(); ++i) {
        EXPECT_GE(wide[i].front().score, one[i].front().score - 1e-5) << batch[i]->instr_id;
        better += wide[i].front().score - one[i].front().score;
      }
    }
    EXPECT_GT(better, 0.0) << "the wider search never found a better route";
  }
}

TEST_F(FollowerSearch, UnknownModesAndBeamSizesAreRefused) {
  const auto batch = val_batches(2).front();
  try {
    agent().decode(batch, agents::DecodeOptions{"sideways", 3});
    FAIL() << "no error";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("--decode"), std::string::npos) << e.what();
  }
  EXPECT_THROW(agent().candidates(batch, agents::DecodeOptions{"beam", 0}), DataError);
  EXPECT_THROW(agent().candidates(batch, agents::DecodeOptions{"greedy", 1}), DataError);
}

// Through the trainer and evaluate_run: a beam decode of a run is written under its own name and
// leaves the greedy results alone; seq2seq refuses beam naming --decode.
TEST_F(FollowerSearch, EvaluateRunNamesTheResultsByDecoding) {
  const auto dir =
      (fs::temp_directory_path() / ("vln_follower_search_run_" + std::to_string(::getpid())))
          .string();
  fs::remove_all(dir);
  train::TrainOptions options;
  options.run_dir = dir;
  options.progress = false;
  train::train_run(make_recipe({"train.iters=4", "train.val_interval=4",
                                "data.val_splits=[\"val_seen\"]", "data.max_val_episodes=8"}),
                   options);
  const auto greedy = decode::evaluate_run(dir, "val_seen", "last", "", "", false);
  EXPECT_EQ(greedy.results_path, dir + "/results_val_seen_last.json");
  const auto beam = decode::evaluate_run(dir, "val_seen", "last", "", "", false, "",
                                         agents::DecodeOptions{"beam", 3});
  EXPECT_EQ(beam.results_path, dir + "/results_val_seen_last_beam3.json");
  EXPECT_TRUE(io::exists(greedy.results_path));
  EXPECT_TRUE(io::exists(beam.results_path));
  EXPECT_THROW(decode::evaluate_run(dir, "val_seen", "last", "", "", false, "",
                                    agents::DecodeOptions{"pragmatic", 3}),
               DataError);
  fs::remove_all(dir);

  agents::Workspace ws(make_recipe({"agent.kind=seq2seq"}));
  auto seq2seq = agents::make_agent(ws, torch::kCPU);
  try {
    seq2seq->decode(val_batches(2).front(), agents::DecodeOptions{"beam", 3});
    FAIL() << "no error";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("--decode"), std::string::npos) << e.what();
  }
}

// How long a K = 10 beam decode of the whole tiny val_seen split takes (printed, not asserted:
// the measured times are in the report).
TEST_F(FollowerSearch, TimesBeamTenOverTheSplit) {
  const auto start = std::chrono::steady_clock::now();
  std::size_t episodes = 0;
  for (const auto& batch : val_batches()) {
    episodes += agent().decode(batch, agents::DecodeOptions{"beam", 10}).size();
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(episodes, g_trained->val.size());
  std::printf("[ timing ] beam 10: %zu episodes in %.2f s\n", episodes, seconds);
}
