// Reference agents on the real R2R val splits (../shared/data): oracle and stop baselines.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>

#include "vln/core/error.hpp"
#include "vln/data/dataset.hpp"
#include "vln/eval/metrics.hpp"
#include "vln/eval/reference_agents.hpp"
#include "vln/eval/results.hpp"
#include "vln/graph/nav_graph.hpp"
#include "vln/sim/panoramic_env.hpp"

namespace {

const std::string kData = VLN_SHARED_DATA;

bool have_data() {
  return std::filesystem::exists(kData + "/r2r/R2R_val_unseen.json") &&
         std::filesystem::exists(kData + "/connectivity/scans.txt");
}

struct Real {
  vln::data::Dataset dataset{kData + "/r2r", kData + "/connectivity"};
  vln::graph::NavGraphSet graphs{dataset.connectivity_dir()};
};

TEST(EvalR2R, ShortestAgentIsPerfect) {
  if (!have_data()) GTEST_SKIP() << "real R2R data not found under " << kData;
  Real r;
  for (const char* split : {"val_unseen", "val_seen"}) {
    auto episodes = r.dataset.load_episodes(split);
    vln::eval::Evaluator ev(r.graphs, episodes, split);
    auto report = ev.evaluate(vln::eval::shortest_agent(episodes, r.graphs), "shortest");
    const auto& s = report.summary;
    EXPECT_EQ(s.success_rate, 1.0) << split;
    EXPECT_EQ(s.oracle_rate, 1.0) << split;
    EXPECT_EQ(s.nav_error, 0.0) << split;
    EXPECT_EQ(s.spl, 1.0) << split;
    EXPECT_DOUBLE_EQ(s.trajectory_length, s.trajectory_length);
    for (const auto& e : report.episodes) {
      ASSERT_EQ(e.nav_error, 0.0) << e.instr_id;
      ASSERT_EQ(e.trajectory_length, e.shortest_length) << e.instr_id;
      ASSERT_GT(e.ndtw, 0.7) << e.instr_id;  // < 1 only where the graph's path differs from R2R's
    }
  }
}

// val_seen path 757 has a fourth instruction; the official eval.py scores 757_0..2 only.
TEST(EvalR2R, OfficialRuleScores1020OfValSeen) {
  if (!have_data()) GTEST_SKIP() << "real R2R data not found under " << kData;
  Real r;
  auto episodes = r.dataset.load_episodes("val_seen");
  ASSERT_EQ(episodes.size(), 1021u);
  vln::eval::Evaluator ev(r.graphs, episodes, "val_seen");
  auto results = vln::eval::stop_agent(episodes);
  auto official = ev.evaluate(results, "stop");
  EXPECT_EQ(official.summary.episodes, 1020u);
  EXPECT_EQ(official.unscored_instructions, 1u);
  for (const auto& e : official.episodes) ASSERT_NE(e.instr_id, "757_3");
  vln::eval::EvalOptions all;
  all.instructions = vln::eval::InstructionRule::kAll;
  EXPECT_EQ(ev.evaluate(results, "stop", all).summary.episodes, 1021u);
  // The official script accepts a file without 757_3.
  results.erase(std::remove_if(results.begin(), results.end(),
                               [](const auto& a) { return a.instr_id == "757_3"; }),
                results.end());
  ASSERT_EQ(results.size(), 1020u);
  EXPECT_EQ(ev.evaluate(results, "stop").summary.episodes, 1020u);
  EXPECT_THROW(ev.evaluate(results, "stop", all), vln::DataError);
}

TEST(EvalR2R, StopAgentNeverSucceedsOnValUnseen) {
  if (!have_data()) GTEST_SKIP() << "real R2R data not found under " << kData;
  Real r;
  auto episodes = r.dataset.load_episodes("val_unseen");
  vln::eval::Evaluator ev(r.graphs, episodes, "val_unseen");
  auto report = ev.evaluate(vln::eval::stop_agent(episodes), "stop");
  // Checked on the files: no val_unseen start is within 3 m (graph distance) of its goal, so SR
  // and OSR are exactly 0 and NE is the mean shortest-path length.
  EXPECT_EQ(report.summary.success_rate, 0.0);
  EXPECT_EQ(report.summary.oracle_rate, 0.0);
  EXPECT_EQ(report.summary.trajectory_length, 0.0);
  EXPECT_EQ(report.summary.steps, 0.0);
  EXPECT_NEAR(report.summary.nav_error, 9.4797, 5e-5);
}

TEST(EvalR2R, RandomAgentIsDeterministicAndLikeThePaper) {
  if (!have_data()) GTEST_SKIP() << "real R2R data not found under " << kData;
  Real r;
  auto episodes = r.dataset.load_episodes("val_unseen");
  auto a = vln::eval::random_agent(episodes, r.graphs, 1);
  EXPECT_EQ(vln::eval::write_results(a),
            vln::eval::write_results(vln::eval::random_agent(episodes, r.graphs, 1)));
  EXPECT_NE(vln::eval::write_results(a),
            vln::eval::write_results(vln::eval::random_agent(episodes, r.graphs, 2)));
  vln::eval::Evaluator ev(r.graphs, episodes, "val_unseen");
  auto s = ev.evaluate(a, "random").summary;
  // Anderson et al. 2018 report SR 16.3%, NE 9.23 m, TL 9.77 m for the random agent.
  EXPECT_GT(s.success_rate, 0.12);
  EXPECT_LT(s.success_rate, 0.20);
  EXPECT_NEAR(s.trajectory_length, 9.8, 0.6);
  EXPECT_NEAR(s.nav_error, 9.3, 0.6);
}

TEST(EvalR2R, TeacherAgentCeilingOnValUnseen) {
  if (!have_data()) GTEST_SKIP() << "real R2R data not found under " << kData;
  Real r;
  auto episodes = r.dataset.load_episodes("val_unseen");
  vln::eval::Evaluator ev(r.graphs, episodes, "val_unseen");
  auto t20 = ev.evaluate(vln::eval::teacher_agent(episodes, r.graphs, 20), "teacher").summary;
  auto t60 = ev.evaluate(vln::eval::teacher_agent(episodes, r.graphs, 60), "teacher").summary;
  // forward = navigable index 1 takes the teacher off the shortest path on 56 % of episodes
  // (docs/synthetic_world.md) and past the 20-action budget on some: not perfect, far above
  // any learned Seq2Seq (20 % SR in the paper), and more budget helps.
  EXPECT_GT(t20.success_rate, 0.9);
  EXPECT_LT(t20.success_rate, 1.0);
  EXPECT_LT(t20.spl, t20.success_rate);
  EXPECT_GT(t60.success_rate, t20.success_rate);
  EXPECT_LE(t20.steps, 20.0);
}

// The panoramic teacher's trajectories are exactly the executor's (PanoramicEnv driven by its
// teacher here, one episode in 7), and it succeeds on every val_unseen episode along a
// shortest path; with no budget it stays at the start.
TEST(EvalR2R, PanoramicTeacherIsTheExecutorAndSucceedsEverywhere) {
  if (!have_data()) GTEST_SKIP() << "real R2R data not found under " << kData;
  Real r;
  auto episodes = r.dataset.load_episodes("val_unseen");
  const auto results = vln::eval::panoramic_teacher_agent(episodes, r.graphs, 20);
  ASSERT_EQ(results.size(), episodes.size());
  auto navigable = std::make_shared<vln::sim::NavigableCache>(r.graphs, vln::sim::SimConfig{});
  vln::sim::PanoramicEnv env(std::make_shared<vln::sim::PanoramaCache>(navigable), nullptr, 1);
  for (std::size_t e = 0; e < episodes.size(); e += 7) {
    env.reset({&episodes[e]});
    while (!env.ended(0)) env.step(env.teacher_choices());
    const auto expected = env.trajectory(0);
    const auto& got = results[e].trajectory;
    ASSERT_EQ(got.size(), expected.size()) << episodes[e].instr_id;
    for (std::size_t k = 0; k < got.size(); ++k) {
      EXPECT_EQ(got[k].viewpoint, expected[k].viewpoint);
      EXPECT_EQ(got[k].heading, expected[k].heading);
      EXPECT_EQ(got[k].elevation, expected[k].elevation);
    }
  }
  vln::eval::Evaluator ev(r.graphs, episodes, "val_unseen");
  const auto s = ev.evaluate(results, "panoramic teacher").summary;
  EXPECT_EQ(s.success_rate, 1.0);
  EXPECT_EQ(s.nav_error, 0.0);
  EXPECT_GT(s.spl, 0.9999);
  EXPECT_GT(s.steps, 20.0);  // every 30-degree turn is an entry (EnvDrop, digest 2.5)
  const auto zero = ev.evaluate(vln::eval::panoramic_teacher_agent(episodes, r.graphs, 0), "t0");
  EXPECT_EQ(zero.summary.success_rate, 0.0);
  EXPECT_EQ(zero.summary.steps, 0.0);
  EXPECT_THROW(vln::eval::panoramic_teacher_agent(episodes, r.graphs, -1), vln::DataError);
}

}  // namespace
