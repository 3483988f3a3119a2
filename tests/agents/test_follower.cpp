// The Speaker-Follower follower (agent.kind "follower") on a tiny synthetic world: the factory,
// one training step's loss and gradients, the teacher-forced rollout, greedy decoding and a short
// training run through the generic trainer.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "../common/tiny_world.hpp"
#include "vln/agents/agent.hpp"
#include "vln/agents/registry.hpp"
#include "vln/agents/speaker_follower/follower_agent.hpp"
#include "vln/core/error.hpp"
#include "vln/core/log.hpp"
#include "vln/data/dataset.hpp"
#include "vln/decode/decode.hpp"
#include "vln/train/trainer.hpp"

namespace fs = std::filesystem;
using namespace vln;

namespace {

class FollowerTinyWorld : public ::testing::Test {
 protected:
  static recipe::Recipe recipe(std::vector<std::string> extra = {}) {
    std::vector<std::string> sets = {"data.dir=\"" + vln::test::tiny_world() + "\"",
                                     "data.features=synthetic",
                                     "agent.kind=follower",
                                     "model.word_embedding=16",
                                     "model.hidden=24",
                                     "train.batch_size=8",
                                     "train.max_episode_len=10",
                                     "tokenizer.min_count=1",
                                     "model.dropout=0"};
    sets.insert(sets.end(), extra.begin(), extra.end());
    return recipe::parse_recipe(nlohmann::json::object(), "test", sets);
  }

  static std::vector<const data::Episode*> batch(const agents::Workspace& ws, std::size_t n) {
    std::vector<const data::Episode*> out;
    for (std::size_t i = 0; i < n && i < ws.train_episodes.size(); ++i)
      out.push_back(&ws.train_episodes[i]);
    return out;
  }
};

// Sum of |d loss / d p| over the parameters whose name starts with `prefix`.
double gradient_mass(agents::FollowerAgent& agent, const torch::Tensor& loss,
                     const std::string& prefix) {
  std::vector<torch::Tensor> params;
  for (const auto& p : agent.model()->named_parameters())
    if (p.key().rfind(prefix, 0) == 0) params.push_back(p.value());
  EXPECT_FALSE(params.empty()) << prefix;
  auto grads = torch::autograd::grad({loss}, params, {}, /*retain_graph=*/true,
                                     /*create_graph=*/false, /*allow_unused=*/true);
  double mass = 0;
  for (const auto& g : grads)
    if (g.defined()) mass += g.abs().sum().item<double>();
  return mass;
}

// Metres walked along a trajectory's viewpoint changes, each of which must be a graph edge.
double walked_along_edges(const graph::ScanGraph& g,
                          const std::vector<data::TrajectoryPoint>& trajectory) {
  double metres = 0;
  for (std::size_t k = 1; k < trajectory.size(); ++k) {
    const auto from = g.index_or_throw(trajectory[k - 1].viewpoint);
    const auto to = g.index_or_throw(trajectory[k].viewpoint);
    if (from == to) continue;
    EXPECT_TRUE(g.adjacent(from, to))
        << trajectory[k - 1].viewpoint << " -> " << trajectory[k].viewpoint;
    metres += g.distance(from, to);
  }
  return metres;
}

// One training step's loss is finite and positive and reaches the encoder and the decoder.
void expect_a_useful_step(agents::FollowerAgent& agent, const agents::StepLosses& losses) {
  const double loss = losses.total.item<double>();
  EXPECT_TRUE(std::isfinite(loss));
  EXPECT_GT(loss, 0.0);
  ASSERT_EQ(losses.terms.size(), 1u);
  EXPECT_EQ(losses.terms[0].first, "il");
  EXPECT_GE(losses.stats["steps"].get<int>(), 1);
  EXPECT_LE(losses.stats["steps"].get<int>(), 10);
  EXPECT_GE(losses.stats["decisions"].get<int>(), 8);  // every agent decides at step 0
  EXPECT_GT(gradient_mass(agent, losses.total, "encoder."), 0.0);
  EXPECT_GT(gradient_mass(agent, losses.total, "decoder.visual_attention."), 0.0);
  EXPECT_GT(gradient_mass(agent, losses.total, "decoder.scoring."), 0.0);
  EXPECT_GT(gradient_mass(agent, losses.total, "decoder.lstm."), 0.0);
}

std::vector<nlohmann::json> read_log(const std::string& dir) {
  std::vector<nlohmann::json> lines;
  std::ifstream in(dir + "/log.jsonl");
  std::string line;
  while (std::getline(in, line)) lines.push_back(nlohmann::json::parse(line));
  return lines;
}

}  // namespace

// The decoder step on hand-made inputs: the visual attention is a convex combination of the raw
// panorama rows, padded candidates get -inf, and the state has the hidden size.
TEST(FollowerModel, DecoderStepAttendsRawRowsAndMasksPaddedCandidates) {
  models::FollowerConfig config;
  config.vocab_size = 10;
  config.word_embedding = 8;
  config.hidden = 12;
  config.embedding_dim = 6;
  config.attention_dim = 5;
  config.dropout = 0;
  torch::manual_seed(3);
  models::FollowerModel model(config);
  model->eval();
  auto tokens = torch::tensor({4, 5, 2, 6, 2, 0}, torch::kLong).view({2, 3});
  auto encoded = model->encoder->forward(tokens, torch::tensor({3, 2}, torch::kLong));
  // Agent 0 sees one row repeated 36 times: whatever the weights, the attended row is that row.
  auto row = torch::arange(6, torch::kFloat);
  auto panorama = torch::stack({row.expand({36, 6}), torch::randn({36, 6})});
  auto actions = torch::randn({2, 3, 6});
  auto padding = torch::tensor({0, 0, 1, 0, 0, 0}, torch::kBool).view({2, 3});
  auto step = model->decoder->forward(torch::zeros({2, 6}), panorama, actions, padding, encoded.h0,
                                      encoded.c0, encoded);
  EXPECT_EQ(step.h.sizes(), (std::vector<std::int64_t>{2, 12}));
  EXPECT_EQ(step.logits.sizes(), (std::vector<std::int64_t>{2, 3}));
  EXPECT_TRUE(std::isinf(step.logits[0][2].item<float>()));
  EXPECT_LT(step.logits[0][2].item<float>(), 0.0f);
  EXPECT_TRUE(torch::isfinite(step.logits[1]).all().item<bool>());
  EXPECT_TRUE(torch::allclose(step.visual_attention.sum(1), torch::ones({2})));
  models::VisualSoftDotAttention attention(12, 6, 5);
  auto [attended, weights] = attention->forward(encoded.h0, panorama);
  EXPECT_TRUE(torch::allclose(attended[0], row, 1e-5, 1e-5));
  EXPECT_TRUE(torch::allclose(attended[1], (panorama[1] * weights[1].unsqueeze(1)).sum(0)));
}

TEST_F(FollowerTinyWorld, FactoryBuildsTheFollower) {
  agents::Workspace ws(recipe());
  auto agent = agents::make_agent(ws, torch::kCPU);
  EXPECT_EQ(agent->kind(), "follower");
  ASSERT_EQ(agent->modules().size(), 1u);
  EXPECT_EQ(agent->modules()[0].name, "model");
  ASSERT_EQ(agent->optimizers().size(), 1u);
  const auto signature = agent->signature();
  EXPECT_EQ(signature["agent"], "follower");
  EXPECT_EQ(signature["model"]["hidden"], 24);
  EXPECT_EQ(signature["model"]["embedding_dim"], ws.feature_dim() + sim::kSfLocEmbeddingSize);
  EXPECT_THROW(agent->decode(batch(ws, 2), agents::DecodeOptions{"sideways", 4}), DataError);
  EXPECT_EQ(agent->decode(batch(ws, 2), agents::DecodeOptions{"beam", 4}).size(), 2u);
  // An attachment the follower does not have is refused, naming the key; and seq2seq refuses
  // the follower's.
  agents::Workspace causal_ws(recipe({"causal.enabled=true", "causal.attach=input_feature"}));
  try {
    agents::make_agent(causal_ws, torch::kCPU);
    FAIL() << "accepted a follower with input_feature";
  } catch (const DataError& e) {
    EXPECT_EQ(e.field(), "causal.attach");
  }
  agents::Workspace seq_ws(
      recipe({"agent.kind=seq2seq", "causal.enabled=true", "causal.attach=attended_view"}));
  try {
    agents::make_agent(seq_ws, torch::kCPU);
    FAIL() << "accepted seq2seq with attended_view";
  } catch (const DataError& e) {
    EXPECT_EQ(e.field(), "causal.attach");
  }
}

// causal.attach attended_view (digest 7): f~_t, u_t -> f~_{t+1}. The term reaches the visual
// attention that makes f~ (the policy's own representation) only through the prediction when
// the target is detached; a live target reaches it through the target too.
TEST_F(FollowerTinyWorld, AttendedViewCausalTermReachesThePolicy) {
  for (const std::string target : {"detached", "live"}) {
    SCOPED_TRACE(target);
    agents::Workspace ws(
        recipe({"causal.enabled=true", "causal.attach=attended_view", "causal.target=" + target}));
    agents::FollowerAgent agent(ws, torch::kCPU);
    ASSERT_EQ(agent.modules().size(), 2u);
    EXPECT_EQ(agent.modules()[1].name, "causal");
    EXPECT_EQ(agent.signature()["causal"]["attach"], "attended_view");
    torch::manual_seed(4);
    auto losses = agent.train_step(batch(ws, 8), /*diagnose=*/true);
    ASSERT_EQ(losses.terms.size(), 2u);
    EXPECT_EQ(losses.terms[1].first, "causal");
    const auto causal = losses.terms[1].second;
    EXPECT_GT(causal.item<double>(), 0.0);
    EXPECT_NEAR(losses.total.item<double>(),
                losses.terms[0].second.item<double>() + causal.item<double>(), 1e-3);
    EXPECT_GT(losses.stats["causal_transitions"].get<std::int64_t>(), 0);
    EXPECT_GT(losses.stats["causal_shared_parameters"].get<std::int64_t>(), 0);
    EXPECT_TRUE(losses.stats.contains("collapsed_dims"));
    EXPECT_GT(gradient_mass(agent, causal, "decoder.visual_attention."), 0.0);
    EXPECT_GT(gradient_mass(agent, causal, "decoder.lstm."), 0.0);  // h_{t-1} is the query
  }
  // With a zero predictor only the target can carry gradient: none when it is detached.
  for (const std::string target : {"detached", "live"}) {
    SCOPED_TRACE(target);
    agents::Workspace ws(
        recipe({"causal.enabled=true", "causal.attach=attended_view", "causal.target=" + target}));
    agents::FollowerAgent agent(ws, torch::kCPU);
    {
      torch::NoGradGuard no_grad;
      for (auto& p : agent.modules()[1].module->parameters()) p.zero_();
    }
    torch::manual_seed(4);
    auto losses = agent.train_step(batch(ws, 8), false);
    const double mass = gradient_mass(agent, losses.terms[1].second, "decoder.visual_attention.");
    if (target == "detached") {
      EXPECT_EQ(mass, 0.0);
    } else {
      EXPECT_GT(mass, 0.0);
    }
  }
}

// causal.attach candidate: h_a = the chosen candidate's row, which in Speaker-Follower is u_t
// itself, so it is the attended_view transition: the same losses from the same seed.
TEST_F(FollowerTinyWorld, CandidateAttachmentIsTheAttendedViewTransition) {
  std::vector<double> totals;
  for (const std::string attach : {"attended_view", "candidate"}) {
    agents::Workspace ws(recipe({"causal.enabled=true", "causal.attach=" + attach}));
    agents::FollowerAgent agent(ws, torch::kCPU);
    EXPECT_EQ(agent.signature()["causal"]["attach"], attach);
    torch::manual_seed(4);
    auto losses = agent.train_step(batch(ws, 8), false);
    ASSERT_EQ(losses.terms.size(), 2u);
    EXPECT_GT(losses.terms[1].second.item<double>(), 0.0);
    totals.push_back(losses.total.item<double>());
  }
  EXPECT_EQ(totals[0], totals[1]);
}

// model.visual_projection N: the attention reads LayerNorm(ReLU(W r)) of each row, so f~_t is
// N-dimensional and learned; the visual_projection attachment's term reaches W through the
// prediction's input. Off, the parameters are exactly the reference follower's.
TEST_F(FollowerTinyWorld, ProjectionVariantMakesTheAttendedFeatureLearned) {
  agents::Workspace plain_ws(recipe());
  agents::FollowerAgent plain(plain_ws, torch::kCPU);
  agents::Workspace ws(recipe(
      {"model.visual_projection=12", "causal.enabled=true", "causal.attach=visual_projection"}));
  agents::FollowerAgent agent(ws, torch::kCPU);
  EXPECT_EQ(agent.signature()["model"]["visual_projection"], 12);
  EXPECT_FALSE(plain.signature()["model"].contains("visual_projection"));
  const auto names = [](agents::FollowerAgent& a) {
    std::vector<std::string> out;
    for (const auto& p : a.model()->named_parameters()) out.push_back(p.key());
    return out;
  };
  auto projected_names = names(agent), plain_names = names(plain);
  ASSERT_EQ(projected_names.size(), plain_names.size() + 4);  // W, b, LayerNorm weight, bias
  EXPECT_EQ(projected_names.back(), "decoder.projection_norm.bias");
  torch::manual_seed(4);
  auto losses = agent.train_step(batch(ws, 8), /*diagnose=*/true);
  ASSERT_EQ(losses.terms.size(), 2u);
  const auto causal = losses.terms[1].second;
  EXPECT_GT(causal.item<double>(), 0.0);
  EXPECT_GT(gradient_mass(agent, causal, "decoder.projection."), 0.0);
  EXPECT_GT(gradient_mass(agent, losses.terms[0].second, "decoder.projection."), 0.0);
  expect_a_useful_step(plain, plain.train_step(batch(plain_ws, 8), false));
}

// Each configuration has one name: the projection's f~_t is visual_projection, which needs the
// projection; the speaker has neither.
TEST_F(FollowerTinyWorld, AttachmentsAndProjectionRefusedWhereTheyDoNotApply) {
  const std::vector<std::pair<std::vector<std::string>, std::string>> refused = {
      {{"model.visual_projection=12", "causal.enabled=true", "causal.attach=attended_view"},
       "causal.attach"},
      {{"model.visual_projection=12", "causal.enabled=true", "causal.attach=candidate"},
       "causal.attach"},
      {{"causal.enabled=true", "causal.attach=visual_projection"}, "model.visual_projection"},
      {{"agent.kind=speaker", "model.visual_projection=12"}, "model.visual_projection"},
      {{"agent.kind=speaker", "causal.enabled=true", "causal.attach=candidate"}, "causal.attach"}};
  for (const auto& [sets, field] : refused) {
    SCOPED_TRACE(sets.back());
    try {
      agents::Workspace ws(recipe(sets));
      agents::make_agent(ws, torch::kCPU);
      FAIL() << "accepted";
    } catch (const DataError& e) {
      EXPECT_EQ(e.field(), field) << e.what();
    }
  }
}

TEST_F(FollowerTinyWorld, TrainingStepHasAFiniteLossWithGradientOnEncoderAndDecoder) {
  for (const std::string feedback : {"sample", "argmax"}) {
    SCOPED_TRACE(feedback);
    agents::Workspace ws(recipe({"train.feedback=" + feedback}));
    agents::FollowerAgent agent(ws, torch::kCPU);
    expect_a_useful_step(agent, agent.train_step(batch(ws, 8), false));
  }
}
// Teacher forcing acts out the candidate teacher: every agent walks a shortest path to its goal
// along graph edges and stops there.
TEST_F(FollowerTinyWorld, TeacherForcedRolloutFollowsTheShortestPath) {
  agents::Workspace ws(recipe());
  agents::FollowerAgent agent(ws, torch::kCPU);
  sim::SpeakerFollowerEnv env(ws.nav_cache, ws.features.get(), 8);
  const auto episodes = batch(ws, 8);
  std::vector<eval::AgentResult> results;
  auto rollout = agent.rollout(env, episodes, recipe::Feedback::kTeacher, /*train=*/true, &results);
  EXPECT_TRUE(std::isfinite(rollout.loss.item<double>()));
  ASSERT_EQ(results.size(), episodes.size());
  for (std::size_t i = 0; i < episodes.size(); ++i) {
    SCOPED_TRACE(episodes[i]->instr_id);
    EXPECT_TRUE(env.ended(i));
    const auto& g = env.graph(i);
    const auto& t = results[i].trajectory;
    ASSERT_FALSE(t.empty());
    EXPECT_EQ(t.front().viewpoint, episodes[i]->path.front());
    EXPECT_EQ(t.back().viewpoint, episodes[i]->path.back());
    EXPECT_NEAR(walked_along_edges(g, t),
                g.distance(g.index_or_throw(episodes[i]->path.front()),
                           g.index_or_throw(episodes[i]->path.back())),
                1e-6);
  }
}

TEST_F(FollowerTinyWorld, GreedyDecodeGivesOneResultPerEpisodeMovingAlongEdges) {
  agents::Workspace ws(recipe());
  auto agent = agents::make_agent(ws, torch::kCPU);
  const auto episodes = batch(ws, 6);
  const auto results = agent->decode(episodes, agents::DecodeOptions{});
  ASSERT_EQ(results.size(), episodes.size());
  const auto& graphs = *ws.graphs;
  for (std::size_t i = 0; i < episodes.size(); ++i) {
    EXPECT_EQ(results[i].instr_id, episodes[i]->instr_id);
    ASSERT_FALSE(results[i].trajectory.empty());
    EXPECT_EQ(results[i].trajectory.front().viewpoint, episodes[i]->path.front());
    walked_along_edges(graphs.scan(episodes[i]->scan), results[i].trajectory);
  }
  // Decoding is deterministic and leaves the modules in the mode it found them.
  agent->set_training(true);
  EXPECT_EQ(agent->decode(episodes, agents::DecodeOptions{})[0].trajectory.size(),
            results[0].trajectory.size());
  EXPECT_TRUE(agent->modules()[0].module->is_training());
}

TEST_F(FollowerTinyWorld, ShortTrainingLowersTheLoss) {
  const auto dir =
      (fs::temp_directory_path() / ("vln_follower_run_" + std::to_string(::getpid()))).string();
  fs::remove_all(dir);
  auto r =
      recipe({"train.iters=60", "train.val_interval=60", "train.lr=0.005", "train.feedback=teacher",
              "data.val_splits=[\"val_seen\"]", "data.max_val_episodes=8"});
  train::TrainOptions options;
  options.run_dir = dir;
  options.progress = false;
  auto summary = train::train_run(r, options);
  EXPECT_EQ(summary.iterations, 60);
  double first = 0, last = 0;
  int n_first = 0, n_last = 0;
  for (const auto& line : read_log(dir)) {
    if (line["type"] != "train") continue;
    const int it = line["iter"];
    if (it <= 10) first += line["loss_il"].get<double>(), ++n_first;
    if (it > 50) last += line["loss_il"].get<double>(), ++n_last;
  }
  ASSERT_EQ(n_first, 10);
  ASSERT_EQ(n_last, 10);
  EXPECT_LT(last / n_last, 0.8 * (first / n_first)) << "loss did not go down";
  // The checkpoint loads back into a follower that decodes every episode of a split.
  const auto episodes = data::Dataset(vln::test::tiny_world()).load_episodes("val_seen");
  const auto decoded = decode::decode_run(dir, episodes, "last", "", "", false);
  EXPECT_EQ(decoded.checkpoint_iteration, 60);
  ASSERT_EQ(decoded.results.size(), episodes.size());
  EXPECT_EQ(decoded.results.back().instr_id, episodes.back().instr_id);
  fs::remove_all(dir);
}
