// EnvDrop's listener (agent.kind "envdrop"): the decoder step on hand-made inputs, the factory
// and what it refuses, the IL and IL + RL training steps, the causal module's two attachments,
// a short IL + RL run against the random agent, and --resume.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include "../common/tiny_world.hpp"
#include "vln/agents/agent.hpp"
#include "vln/agents/envdrop/envdrop_agent.hpp"
#include "vln/agents/registry.hpp"
#include "vln/core/error.hpp"
#include "vln/data/dataset.hpp"
#include "vln/decode/decode.hpp"
#include "vln/eval/metrics.hpp"
#include "vln/eval/reference_agents.hpp"
#include "vln/train/checkpoint.hpp"
#include "vln/train/trainer.hpp"

namespace fs = std::filesystem;
using namespace vln;

namespace {

class EnvDropTinyWorld : public ::testing::Test {
 protected:
  static recipe::Recipe recipe(std::vector<std::string> extra = {}) {
    std::vector<std::string> sets = {"data.dir=\"" + vln::test::tiny_world() + "\"",
                                     "data.features=synthetic",
                                     "agent.kind=envdrop",
                                     "model.word_embedding=16",
                                     "model.action_embedding=8",
                                     "model.hidden=24",
                                     "train.batch_size=8",
                                     "train.max_episode_len=8",
                                     "train.optimizer=rmsprop",
                                     "train.weight_decay=0",
                                     "tokenizer.min_count=1"};
    sets.insert(sets.end(), extra.begin(), extra.end());
    return recipe::parse_recipe(nlohmann::json::object(), "test", sets);
  }

  static std::vector<const data::Episode*> batch(const agents::Workspace& ws, std::size_t n,
                                                 std::size_t from = 0) {
    std::vector<const data::Episode*> out;
    for (std::size_t i = from; i < from + n && i < ws.train_episodes.size(); ++i)
      out.push_back(&ws.train_episodes[i]);
    return out;
  }

  static std::string run_dir(const std::string& name) {
    auto dir =
        fs::temp_directory_path() / ("vln_envdrop_" + name + "_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    return dir.string();
  }
};

// Sum of |d loss / d p| over the listener's parameters whose name starts with `prefix`.
double gradient_mass(agents::EnvDropAgent& agent, const torch::Tensor& loss,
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

std::vector<std::string> term_names(const agents::StepLosses& losses) {
  std::vector<std::string> names;
  for (const auto& term : losses.terms) names.push_back(term.first);
  return names;
}

double sum_of_terms(const agents::StepLosses& losses) {
  double total = 0;
  for (const auto& term : losses.terms) total += term.second.item<double>();
  return total;
}

std::vector<nlohmann::json> read_log(const std::string& dir) {
  std::vector<nlohmann::json> lines;
  std::ifstream in(dir + "/log.jsonl");
  std::string line;
  while (std::getline(in, line)) lines.push_back(nlohmann::json::parse(line));
  return lines;
}

models::EnvDropConfig small_config() {
  models::EnvDropConfig config;
  config.vocab_size = 10;
  config.word_embedding = 8;
  config.hidden = 12;
  config.action_embedding = 5;
  config.angle_dim = 4;
  config.feature_dim = 6;
  config.dropout = 0;
  config.feature_dropout = 0;
  return config;
}

}  // namespace

// Shapes, the -inf padding of the candidate logits, STOP's zero row scoring exactly 0, the
// attended view being a convex combination of the rows, and the recurrent state.
TEST(EnvDropModel, DecoderStepShapesAndPaddingMask) {
  torch::manual_seed(3);
  models::EnvDropListener model(small_config());
  model->eval();
  auto tokens = torch::tensor({9, 4, 5, 2, 9, 6, 2, 0}, torch::kLong).view({2, 4});
  auto encoded = model->encoder->forward(tokens, torch::tensor({4, 3}, torch::kLong));
  EXPECT_EQ(encoded.context.sizes(), (std::vector<std::int64_t>{2, 4, 12}));
  EXPECT_EQ(encoded.h0.sizes(), (std::vector<std::int64_t>{2, 12}));
  EXPECT_EQ(encoded.c0.sizes(), (std::vector<std::int64_t>{2, 12}));
  EXPECT_EQ(encoded.context[1][3].abs().sum().item<float>(), 0.0f);  // padding, both directions
  EXPECT_TRUE(encoded.pad_mask[1][3].item<bool>());

  const std::int64_t rows = 10;  // 6 visual + 4 angle columns
  auto row = torch::arange(rows, torch::kFloat) / 10.0;
  auto views = torch::stack({row.expand({36, rows}), torch::randn({36, rows})});
  auto candidates = torch::randn({2, 3, rows});
  candidates[0][1].zero_();  // agent 0: one candidate + STOP; agent 1: two + STOP
  candidates[1][2].zero_();
  auto padding = torch::tensor({0, 0, 1, 0, 0, 0}, torch::kBool).view({2, 3});
  auto step = model->decoder->forward(torch::randn({2, 4}), views, candidates, padding, encoded.h0,
                                      encoded.c0, encoded);
  EXPECT_EQ(step.h.sizes(), (std::vector<std::int64_t>{2, 12}));
  EXPECT_EQ(step.c.sizes(), (std::vector<std::int64_t>{2, 12}));
  EXPECT_EQ(step.h_tilde.sizes(), (std::vector<std::int64_t>{2, 12}));
  EXPECT_EQ(step.logits.sizes(), (std::vector<std::int64_t>{2, 3}));
  EXPECT_EQ(step.attended.sizes(), (std::vector<std::int64_t>{2, rows}));
  EXPECT_EQ(step.action_embedding.sizes(), (std::vector<std::int64_t>{2, 5}));
  EXPECT_TRUE(std::isinf(step.logits[0][2].item<float>()));
  EXPECT_LT(step.logits[0][2].item<float>(), 0.0f);
  EXPECT_EQ(step.logits[0][1].item<float>(), 0.0f);  // STOP's zero row
  EXPECT_EQ(step.logits[1][2].item<float>(), 0.0f);
  EXPECT_TRUE(torch::isfinite(step.logits[1]).all().item<bool>());
  EXPECT_TRUE(torch::allclose(step.attended[0], row, 1e-5, 1e-5));    // 36 equal rows
  EXPECT_TRUE((step.action_embedding.abs() < 1).all().item<bool>());  // tanh
  // The next step reads h~_t as its recurrent state: a different h~ changes the outcome.
  auto again = model->decoder->forward(torch::randn({2, 4}), views, candidates, padding,
                                       step.h_tilde, step.c, encoded);
  EXPECT_FALSE(torch::allclose(again.h, step.h));
}

// Feature dropout touches the visual columns only; the angle columns pass unchanged.
TEST(EnvDropModel, FeatureDropoutLeavesTheAngleColumns) {
  auto config = small_config();
  config.feature_dropout = 0.5;
  torch::manual_seed(5);
  models::EnvDropListener model(config);
  model->train();
  auto tokens = torch::tensor({4, 5, 2}, torch::kLong).view({1, 3});
  auto encoded = model->encoder->forward(tokens, torch::tensor({3}, torch::kLong));
  auto candidates = torch::ones({1, 40, 10});
  auto step =
      model->decoder->forward(torch::zeros({1, 4}), torch::ones({1, 36, 10}), candidates,
                              torch::zeros({1, 40}, torch::kBool), encoded.h0, encoded.c0, encoded);
  auto visual = step.candidates.narrow(2, 0, 6), angles = step.candidates.narrow(2, 6, 4);
  EXPECT_TRUE(torch::equal(angles, torch::ones_like(angles)));
  EXPECT_TRUE(((visual == 0) | (visual == 2)).all().item<bool>());
  const double dropped = (visual == 0).to(torch::kDouble).mean().item<double>();
  EXPECT_GT(dropped, 0.3);
  EXPECT_LT(dropped, 0.7);
}

TEST_F(EnvDropTinyWorld, FactoryBuildsTheListenerAndRefusesWhatItLacks) {
  agents::Workspace ws(recipe());
  auto agent = agents::make_agent(ws, torch::kCPU);
  EXPECT_EQ(agent->kind(), "envdrop");
  EXPECT_EQ(agent->batches_per_step(), 1);
  ASSERT_EQ(agent->modules().size(), 1u);
  const auto optimizers = agent->optimizers();
  ASSERT_EQ(optimizers.size(), 3u);
  EXPECT_EQ(optimizers[0].name, "encoder");
  EXPECT_EQ(optimizers[2].name, "critic");
  EXPECT_EQ(agent->gradient_clip_groups().size(), 2u);  // encoder, decoder; not the critic
  const auto signature = agent->signature();
  EXPECT_EQ(signature["agent"], "envdrop");
  EXPECT_EQ(signature["model"]["row_dim"], ws.feature_dim() + sim::kAngleFeatureSize);
  EXPECT_EQ(agent->decode(batch(ws, 2), {}).size(), 2u);
  EXPECT_EQ(agent->decode(batch(ws, 2), agents::DecodeOptions{"beam", 4}).size(), 2u);
  EXPECT_THROW(agent->decode(batch(ws, 2), agents::DecodeOptions{"state_factored", 4}), DataError);

  agents::Workspace sample_ws(recipe({"train.feedback=sample"}));
  EXPECT_EQ(agents::make_agent(sample_ws, torch::kCPU)->batches_per_step(), 2);
  for (const std::string attach : {"attended_view", "candidate"}) {
    agents::Workspace causal_ws(recipe({"causal.enabled=true", "causal.attach=" + attach}));
    auto with_module = agents::make_agent(causal_ws, torch::kCPU);
    EXPECT_EQ(with_module->modules().size(), 2u) << attach;
    EXPECT_EQ(with_module->signature()["causal"]["attach"], attach);
  }
  auto refused_field = [&](const std::vector<std::string>& sets) -> std::string {
    try {
      agents::Workspace bad_ws(recipe(sets));
      agents::make_agent(bad_ws, torch::kCPU);
    } catch (const DataError& e) {
      return e.field();
    }
    return "(accepted)";
  };
  EXPECT_EQ(refused_field({"causal.enabled=true", "causal.attach=input_feature"}), "causal.attach");
  EXPECT_EQ(refused_field({"causal.enabled=true", "causal.attach=sideways"}), "causal.attach");
  EXPECT_EQ(refused_field({"train.feedback=argmax"}), "train.feedback");
  EXPECT_EQ(refused_field({"model.hidden=25"}), "model.hidden");  // two directions of hidden/2
  // Seq2Seq does not take the panoramic agents' candidate attachment.
  EXPECT_EQ(refused_field({"agent.kind=seq2seq", "causal.enabled=true", "causal.attach=candidate"}),
            "causal.attach");
}

// Teacher forcing acts out the candidate teacher: every agent ends at its goal.
TEST_F(EnvDropTinyWorld, TeacherForcedRolloutReachesEveryGoal) {
  agents::Workspace ws(recipe());
  agents::EnvDropAgent agent(ws, torch::kCPU);
  sim::PanoramicEnv env(std::make_shared<const sim::PanoramaCache>(ws.nav_cache), ws.features.get(),
                        8);
  const auto episodes = batch(ws, 8);
  std::vector<eval::AgentResult> results;
  auto rollout = agent.rollout(env, episodes, recipe::Feedback::kTeacher, nullptr, &results);
  EXPECT_GT(rollout.ml_loss.item<double>(), 0.0);
  ASSERT_EQ(results.size(), episodes.size());
  for (std::size_t i = 0; i < episodes.size(); ++i) {
    EXPECT_TRUE(env.ended(i)) << episodes[i]->instr_id;
    EXPECT_EQ(results[i].trajectory.back().viewpoint, episodes[i]->path.back());
  }
}

// teacher: one term, "il" = CE summed / B. sample: "il" weighted by ml_weight on the first half
// of the episodes and "rl" on the second; the critic learns only from "rl".
TEST_F(EnvDropTinyWorld, TrainingStepsHaveTheirTermsAndGradients) {
  agents::Workspace ws(recipe());
  agents::EnvDropAgent teacher(ws, torch::kCPU);
  torch::manual_seed(4);
  auto il = teacher.train_step(batch(ws, 8), false);
  EXPECT_EQ(term_names(il), (std::vector<std::string>{"il"}));
  EXPECT_GT(il.total.item<double>(), 0.0);
  EXPECT_GT(gradient_mass(teacher, il.total, "encoder."), 0.0);
  EXPECT_GT(gradient_mass(teacher, il.total, "decoder.view_attention."), 0.0);
  EXPECT_GT(gradient_mass(teacher, il.total, "decoder.candidate_scoring."), 0.0);
  EXPECT_EQ(gradient_mass(teacher, il.total, "critic."), 0.0);

  agents::Workspace sample_ws(recipe({"train.feedback=sample", "train.ml_weight=0.2"}));
  agents::EnvDropAgent sampler(sample_ws, torch::kCPU);
  torch::manual_seed(4);
  auto both = sampler.train_step(batch(sample_ws, 16), false);
  EXPECT_EQ(term_names(both), (std::vector<std::string>{"il", "rl"}));
  EXPECT_NEAR(both.total.item<double>(), sum_of_terms(both), 1e-4);
  // Same seed, same first batch, same initial weights: the IL term is 0.2 of teacher's.
  EXPECT_NEAR(both.terms[0].second.item<double>(), 0.2 * il.total.item<double>(), 1e-4);
  EXPECT_GT(gradient_mass(sampler, both.terms[1].second, "critic."), 0.0);
  EXPECT_GT(gradient_mass(sampler, both.terms[1].second, "encoder."), 0.0);
  for (const char* key : {"rl_policy", "rl_value", "rl_entropy", "rl_reward_per_episode",
                          "rl_success_rate", "rl_steps"})
    EXPECT_TRUE(both.stats.contains(key)) << key;
  EXPECT_GT(both.stats["rl_value"].get<double>(), 0.0);
  EXPECT_GT(both.stats["rl_entropy"].get<double>(), 0.0);
}

// The causal term is there only with the module, for each attachment, in both rollouts.
TEST_F(EnvDropTinyWorld, CausalTermOnlyWithTheModuleOnEitherAttachment) {
  agents::Workspace off_ws(recipe({"train.feedback=sample"}));
  agents::EnvDropAgent off(off_ws, torch::kCPU);
  auto plain = off.train_step(batch(off_ws, 16), true);
  EXPECT_EQ(term_names(plain), (std::vector<std::string>{"il", "rl"}));
  EXPECT_FALSE(plain.stats.contains("causal_r2"));
  for (const std::string attach : {"attended_view", "candidate"}) {
    SCOPED_TRACE(attach);
    agents::Workspace ws(
        recipe({"train.feedback=sample", "causal.enabled=true", "causal.attach=" + attach}));
    agents::EnvDropAgent agent(ws, torch::kCPU);
    torch::manual_seed(4);
    auto losses = agent.train_step(batch(ws, 16), /*diagnose=*/true);
    EXPECT_EQ(term_names(losses), (std::vector<std::string>{"il", "rl", "causal"}));
    const double causal = losses.terms[2].second.item<double>();
    EXPECT_GT(causal, 0.0);
    EXPECT_NEAR(losses.total.item<double>(), sum_of_terms(losses), 1e-4);  // alpha 1
    EXPECT_GT(losses.stats["causal_transitions"].get<std::int64_t>(), 8);  // both rollouts
    EXPECT_TRUE(losses.stats.contains("causal_r2_vs_copy"));
    EXPECT_GT(losses.stats["causal_shared_parameters"].get<std::int64_t>(), 0);
    EXPECT_TRUE(losses.stats.contains("collapsed_dims"));
    // f~ comes from the view attention: the term reaches it through the prediction.
    EXPECT_GT(gradient_mass(agent, losses.terms[2].second, "decoder.view_attention."), 0.0);
    EXPECT_GT(gradient_mass(agent, losses.terms[2].second, "decoder.action_in."), 0.0);
    // h_a: a~_t (action_embedding 8 columns) or the chosen candidate's row (row_dim columns).
    const std::int64_t row_dim = ws.feature_dim() + sim::kAngleFeatureSize;
    const auto predictor = agent.modules()[1].module->named_parameters()["predictor.weight"];
    EXPECT_EQ(predictor.size(1), row_dim + (attach == "candidate" ? row_dim : 8));
  }
}

// The learned projection variant: the decoder attends over and scores LayerNorm(ReLU(W row)),
// the module on it is `visual_projection` (h_v = the attended projected row, a learned
// representation the term reaches through W), and every other pairing is refused by name.
TEST_F(EnvDropTinyWorld, ProjectionVariantAttendsOverLearnedRowsAndTakesOnlyItsAttachment) {
  agents::Workspace ws(recipe({"train.feedback=sample", "model.visual_projection=6",
                               "causal.enabled=true", "causal.attach=visual_projection"}));
  agents::EnvDropAgent agent(ws, torch::kCPU);
  EXPECT_EQ(agent.signature()["model"]["visual_projection"], 6);
  torch::manual_seed(4);
  auto losses = agent.train_step(batch(ws, 16), /*diagnose=*/false);
  EXPECT_EQ(term_names(losses), (std::vector<std::string>{"il", "rl", "causal"}));
  const auto predictor = agent.modules()[1].module->named_parameters()["predictor.weight"];
  EXPECT_EQ(predictor.size(0), 6);      // predicts the projected row
  EXPECT_EQ(predictor.size(1), 6 + 8);  // [g~_t ; a~_t]
  EXPECT_GT(gradient_mass(agent, losses.terms[2].second, "decoder.projection."), 0.0);
  EXPECT_GT(gradient_mass(agent, losses.terms[0].second, "decoder.projection."), 0.0);
  // Without the module it is the architecture-only control; the reference layout keeps its
  // signature (checkpoints from before the variant still load).
  agents::Workspace plain_ws(recipe({"model.visual_projection=6"}));
  agents::EnvDropAgent plain(plain_ws, torch::kCPU);
  EXPECT_EQ(plain.modules().size(), 1u);
  EXPECT_EQ(plain.decode(batch(plain_ws, 2), {}).size(), 2u);
  agents::Workspace reference_ws(recipe());
  agents::EnvDropAgent reference(reference_ws, torch::kCPU);
  EXPECT_FALSE(reference.signature()["model"].contains("visual_projection"));
  auto refused_field = [&](const std::vector<std::string>& sets) -> std::string {
    try {
      agents::Workspace bad_ws(recipe(sets));
      agents::EnvDropAgent bad(bad_ws, torch::kCPU);
    } catch (const DataError& e) {
      return e.field();
    }
    return "(accepted)";
  };
  for (const std::string attach : {"attended_view", "candidate"})
    EXPECT_EQ(refused_field(
                  {"model.visual_projection=6", "causal.enabled=true", "causal.attach=" + attach}),
              "causal.attach")
        << attach;
  EXPECT_EQ(refused_field({"causal.enabled=true", "causal.attach=visual_projection"}),
            "model.visual_projection");
}

// A short IL + RL run (train.feedback sample) decodes val_seen better than the random agent.
TEST_F(EnvDropTinyWorld, ImitationPlusRlTrainingBeatsTheRandomAgent) {
  const auto dir = run_dir("il_rl");
  auto r = recipe({"train.feedback=sample", "train.iters=120", "train.val_interval=120",
                   "train.lr=0.001", "train.grad_clip=40", "model.dropout=0.1", "model.hidden=64",
                   "model.word_embedding=32", "data.val_splits=[\"val_seen\"]"});
  train::TrainOptions options;
  options.run_dir = dir;
  options.progress = false;
  EXPECT_EQ(train::train_run(r, options).iterations, 120);
  const auto episodes = data::Dataset(vln::test::tiny_world()).load_episodes("val_seen");
  const auto decoded = decode::decode_run(dir, episodes, "last", "", "", false);
  eval::Evaluator evaluator(*decoded.graphs, episodes, "val_seen");
  const auto trained = evaluator.evaluate(decoded.results, "envdrop").summary;
  const auto random =
      evaluator.evaluate(eval::random_agent(episodes, *decoded.graphs, 1), "random").summary;
  std::cout << "val_seen: trained SR " << trained.success_rate << " NE " << trained.nav_error
            << ", random SR " << random.success_rate << " NE " << random.nav_error << "\n";
  EXPECT_GT(trained.success_rate, random.success_rate + 0.1)
      << "trained SR " << trained.success_rate << " NE " << trained.nav_error << ", random SR "
      << random.success_rate << " NE " << random.nav_error;
  EXPECT_LT(trained.nav_error, random.nav_error);
  // Every train record names both terms.
  for (const auto& line : read_log(dir)) {
    if (line["type"] == "train") {
      EXPECT_EQ(line["terms"], nlohmann::json({"il", "rl"}));
    }
  }
  fs::remove_all(dir);
}

// Sampling, dropout, feature dropout, the module's running statistics, four RMSprop
// optimisers and gradient clipping: an interrupted and resumed run ends where the
// uninterrupted one does.
TEST_F(EnvDropTinyWorld, ResumeGivesTheUninterruptedResult) {
  auto r = recipe({"train.feedback=sample", "causal.enabled=true", "causal.attach=candidate",
                   "train.iters=6", "train.val_interval=2", "train.grad_clip=40",
                   "data.val_splits=[\"val_seen\"]", "data.max_val_episodes=6"});
  const auto straight = run_dir("straight"), resumed = run_dir("resumed");
  train::TrainOptions a;
  a.run_dir = straight;
  a.progress = false;
  train::train_run(r, a);
  train::TrainOptions b = a;
  b.run_dir = resumed;
  b.stop_after = 3;  // between checkpoints
  EXPECT_EQ(train::train_run(r, b).iterations, 3);
  b.stop_after = -1;
  b.resume = true;
  EXPECT_EQ(train::train_run(r, b).iterations, 6);
  const auto la = read_log(straight), lb = read_log(resumed);
  ASSERT_EQ(la.size(), lb.size());
  for (std::size_t i = 0; i < la.size(); ++i) EXPECT_EQ(la[i], lb[i]) << i;
  auto parameters_of = [&](const std::string& dir) {
    agents::Workspace ws(r, dir + "/tokenizer.txt");
    agents::EnvDropAgent agent(ws, torch::kCPU);
    train::load_checkpoint(dir + "/checkpoints/last.pt", agent.signature(), agent.modules(), {},
                           false);
    return agent.parameters();
  };
  const auto pa = parameters_of(straight), pb = parameters_of(resumed);
  ASSERT_EQ(pa.size(), pb.size());
  for (std::size_t i = 0; i < pa.size(); ++i) EXPECT_TRUE(torch::equal(pa[i], pb[i])) << i;
  fs::remove_all(straight);
  fs::remove_all(resumed);
}

// train.grad_clip: the trainer clips the listener's encoder and decoder gradients separately
// (EnvDrop's two clip_grad_norm calls). With SGD at lr 1 a step moves each group by exactly its
// clipped gradient, so each group moves by the clip norm; the critic gets no IL gradient.
TEST_F(EnvDropTinyWorld, TrainerClipsTheEncoderAndDecoderGradientsSeparately) {
  const double clip = 1e-3;
  auto r =
      recipe({"train.optimizer=sgd", "train.lr=1", "train.grad_clip=" + std::to_string(clip),
              "train.iters=1", "train.val_interval=1", "model.dropout=0", "model.feature_dropout=0",
              "data.val_splits=[\"val_seen\"]", "data.max_val_episodes=2"});
  const auto dir = run_dir("clip");
  train::TrainOptions options;
  options.run_dir = dir;
  options.progress = false;
  train::train_run(r, options);
  agents::Workspace ws(r, dir + "/tokenizer.txt");
  agents::EnvDropAgent initial(ws, torch::kCPU), trained(ws, torch::kCPU);
  train::load_checkpoint(dir + "/checkpoints/last.pt", trained.signature(), trained.modules(), {},
                         false);
  auto moved = [&](auto initial_part, auto trained_part) {
    double squared = 0;
    const auto a = initial_part->parameters(), b = trained_part->parameters();
    for (std::size_t i = 0; i < a.size(); ++i)
      squared += (b[i] - a[i]).pow(2).sum().template item<double>();
    return std::sqrt(squared);
  };
  EXPECT_NEAR(moved(initial.model()->encoder, trained.model()->encoder), clip, 1e-3 * clip);
  EXPECT_NEAR(moved(initial.model()->decoder, trained.model()->decoder), clip, 1e-3 * clip);
  EXPECT_EQ(moved(initial.model()->critic, trained.model()->critic), 0.0);
  fs::remove_all(dir);
}
