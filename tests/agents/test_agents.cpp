// The agent interface, the optimiser factory and the Seq2Seq causal attachments (CUM v2) on a
// tiny synthetic world.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <string>
#include <vector>

#include "../common/tiny_world.hpp"
#include "vln/agents/agent.hpp"
#include "vln/agents/registry.hpp"
#include "vln/agents/seq2seq/seq2seq_agent.hpp"
#include "vln/core/error.hpp"
#include "vln/core/log.hpp"

namespace fs = std::filesystem;
using namespace vln;

namespace {

class AgentsTinyWorld : public ::testing::Test {
 protected:
  static recipe::Recipe recipe(std::vector<std::string> extra = {}) {
    std::vector<std::string> sets = {"data.dir=\"" + vln::test::tiny_world() + "\"",
                                     "data.features=synthetic",
                                     "model.word_embedding=16",
                                     "model.action_embedding=8",
                                     "model.hidden=24",
                                     "train.batch_size=8",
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
double gradient_mass(agents::Seq2SeqAgent& agent, const torch::Tensor& loss,
                     const std::string& prefix) {
  std::vector<torch::Tensor> params;
  for (const auto& p : agent.model()->named_parameters())
    if (p.key().rfind(prefix, 0) == 0) params.push_back(p.value());
  auto grads = torch::autograd::grad({loss}, params, {}, /*retain_graph=*/true,
                                     /*create_graph=*/false, /*allow_unused=*/true);
  double mass = 0;
  for (const auto& g : grads)
    if (g.defined()) mass += g.abs().sum().item<double>();
  return mass;
}

}  // namespace

// Every registered kind builds through make_agent and says what its table entry says (vln_eval
// reads the table to score a run without building its agent).
TEST_F(AgentsTinyWorld, EveryRegisteredKindBuildsAndProducesWhatItsEntrySays) {
  ASSERT_GE(agents::agent_kinds().size(), 5u);
  for (const auto& kind : agents::agent_kinds()) {
    SCOPED_TRACE(kind.name);
    agents::Workspace ws(recipe({"agent.kind=" + kind.name}));
    const auto agent = agents::make_agent(ws, torch::kCPU);
    EXPECT_EQ(agent->kind(), kind.name);
    EXPECT_EQ(agent->produces(), kind.produces);
    EXPECT_EQ(agent->back_translation_listener() != nullptr, kind.back_translation);
  }
  EXPECT_NE(agents::agent_kinds_markdown().find("| `envdrop` |"), std::string::npos);
  // docs/recipes.md lists the built-in kinds as vln_train --schema prints them.
  std::ifstream in(std::string(VLN_SOURCE_DIR) + "/docs/recipes.md");
  const std::string docs((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(docs.find(agents::agent_kinds_markdown()), std::string::npos)
      << "docs/recipes.md's agent table differs from vln_train --schema";
}

TEST_F(AgentsTinyWorld, FactoryBuildsTheRecipesAgentAndRefusesUnknownKinds) {
  agents::Workspace ws(recipe());
  auto agent = agents::make_agent(ws, torch::kCPU);
  EXPECT_EQ(agent->kind(), "seq2seq");
  ASSERT_EQ(agent->modules().size(), 1u);
  EXPECT_EQ(agent->modules()[0].name, "model");
  ASSERT_EQ(agent->optimizers().size(), 1u);
  EXPECT_EQ(agent->signature()["agent"], "seq2seq");
  EXPECT_EQ(agent->signature()["model"]["hidden"], 24);
  // agent.kind is checked against the registration table, naming the key and the kinds.
  try {
    agents::check_recipe(recipe({"agent.kind=\"hamt\""}));
    FAIL() << "accepted an unknown agent";
  } catch (const DataError& e) {
    EXPECT_EQ(e.field(), "agent.kind");
    EXPECT_NE(std::string(e.what()).find("registered: seq2seq, follower"), std::string::npos)
        << e.what();
  }
  // Decoding through the interface gives one result per episode, greedy only.
  auto results = agent->decode(batch(ws, 3), agents::DecodeOptions{});
  ASSERT_EQ(results.size(), 3u);
  EXPECT_EQ(results[0].instr_id, ws.train_episodes[0].instr_id);
  EXPECT_THROW(agent->decode(batch(ws, 3), agents::DecodeOptions{"beam", 4}), DataError);
}

TEST_F(AgentsTinyWorld, OptimiserComesFromTheRecipe) {
  for (const std::string name : {"adam", "rmsprop", "sgd"}) {
    agents::Workspace ws(recipe({"train.optimizer=" + name, "train.momentum=0.5"}));
    agents::Seq2SeqAgent agent(ws, torch::kCPU);
    auto& opt = agent.optimizer();
    const bool adam = dynamic_cast<torch::optim::Adam*>(&opt) != nullptr;
    const bool rmsprop = dynamic_cast<torch::optim::RMSprop*>(&opt) != nullptr;
    const bool sgd = dynamic_cast<torch::optim::SGD*>(&opt) != nullptr;
    EXPECT_EQ(adam, name == "adam");
    EXPECT_EQ(rmsprop, name == "rmsprop");
    EXPECT_EQ(sgd, name == "sgd");
    EXPECT_DOUBLE_EQ(opt.param_groups()[0].options().get_lr(), ws.recipe.lr);
    // One step moves the parameters.
    auto before = agent.model()->parameters()[0].clone();
    auto losses = agent.train_step(batch(ws, 4), false);
    opt.zero_grad();
    losses.total.backward();
    opt.step();
    EXPECT_GT((agent.model()->parameters()[0] - before).abs().sum().item<double>(), 0.0) << name;
  }
  try {
    recipe({"train.optimizer=\"adagrad\""});
    FAIL() << "accepted an unknown optimiser";
  } catch (const DataError& e) {
    EXPECT_EQ(e.field(), "train.optimizer");
  }
}

TEST_F(AgentsTinyWorld, UnknownOrIncompleteAttachmentIsAnErrorNamingTheKey) {
  try {
    recipe({"causal.enabled=true", "causal.attach=\"decoder_state\""});
    FAIL() << "accepted an unknown attachment";
  } catch (const DataError& e) {
    EXPECT_EQ(e.field(), "causal.attach");
  }
  try {
    recipe({"causal.enabled=true", "causal.attach=\"visual_projection\""});
    FAIL() << "accepted visual_projection without a projection";
  } catch (const DataError& e) {
    EXPECT_EQ(e.field(), "model.visual_projection");
  }
}

TEST_F(AgentsTinyWorld, CausalGradientReachesThePolicyOnlyThroughLearnedAttachments) {
  struct Case {
    std::string attach;
    int projection;
    bool reaches_decoder_lstm, reaches_encoder;
  };
  for (const Case& c :
       {Case{"input_feature", 0, false, false}, Case{"visual_projection", 12, false, false},
        Case{"attended_context", 0, true, true}}) {
    agents::Workspace ws(recipe({"causal.enabled=true", "causal.attach=\"" + c.attach + "\"",
                                 "model.visual_projection=" + std::to_string(c.projection)}));
    agents::Seq2SeqAgent agent(ws, torch::kCPU);
    sim::LowLevelEnv env(ws.nav_cache, ws.features.get(), 8);
    torch::manual_seed(3);
    auto losses = agent.train_rollout(env, batch(ws, 8), recipe::Feedback::kTeacher);
    ASSERT_GT(losses.causal_stats["causal_transitions"].get<std::int64_t>(), 0) << c.attach;
    EXPECT_GT(losses.causal.item<double>(), 0.0) << c.attach;
    EXPECT_GT(gradient_mass(agent, losses.causal, "causal."), 0.0) << c.attach;
    EXPECT_GT(gradient_mass(agent, losses.causal, "decoder.action_embedding"), 0.0) << c.attach;
    // The projection is what visual_projection trains through; h~_t is downstream of the
    // decoder LSTM, the attention and (through the context) the encoder.
    if (c.projection > 0) {
      EXPECT_GT(gradient_mass(agent, losses.causal, "decoder.projection"), 0.0) << c.attach;
    }
    EXPECT_EQ(gradient_mass(agent, losses.causal, "decoder.lstm") > 0, c.reaches_decoder_lstm)
        << c.attach;
    EXPECT_EQ(gradient_mass(agent, losses.causal, "encoder.") > 0, c.reaches_encoder) << c.attach;
    // R^2 statistics exist and the standardised MSE reads as about 1 - R^2 at initialisation.
    EXPECT_TRUE(std::isfinite(losses.causal_stats["causal_r2"].get<double>())) << c.attach;
    EXPECT_NEAR(losses.causal_stats["causal_r2"].get<double>(),
                1.0 - losses.causal_stats["causal_mse_per_dim"].get<double>(), 0.5)
        << c.attach;
    // The diagnostics of a training step on the interface.
    auto step = agent.train_step(batch(ws, 8), /*diagnose=*/true);
    EXPECT_TRUE(step.stats.contains("causal_grad_ratio")) << c.attach;
    EXPECT_GT(step.stats["causal_shared_parameters"].get<std::int64_t>(), 0) << c.attach;
    EXPECT_EQ(step.stats.contains("collapsed_dims"), c.attach != "input_feature") << c.attach;
  }
}

TEST_F(AgentsTinyWorld, DetachedTargetGetsNoGradientLiveTargetDoes) {
  for (const std::string target : {"detached", "live"}) {
    agents::Workspace ws(
        recipe({"causal.enabled=true", "causal.attach=\"visual_projection\"",
                "model.visual_projection=12", "causal.target=\"" + target + "\""}));
    agents::Seq2SeqAgent agent(ws, torch::kCPU);
    {  // A zero predictor no longer depends on g_t: only the target can carry gradient.
      torch::NoGradGuard no_grad;
      for (auto& p : agent.model()->causal->parameters()) p.zero_();
    }
    sim::LowLevelEnv env(ws.nav_cache, ws.features.get(), 8);
    torch::manual_seed(3);
    auto losses = agent.train_rollout(env, batch(ws, 8), recipe::Feedback::kTeacher);
    ASSERT_GT(losses.causal.item<double>(), 0.0);
    const double mass = gradient_mass(agent, losses.causal, "decoder.projection");
    if (target == "detached") {
      EXPECT_EQ(mass, 0.0);
    } else {
      EXPECT_GT(mass, 0.0);
    }
  }
}

TEST_F(AgentsTinyWorld, FixedTargetsAreStandardisedWithTrainStatistics) {
  agents::Workspace ws(recipe({"causal.enabled=true", "causal.attach=\"attended_context\""}));
  agents::Seq2SeqAgent agent(ws, torch::kCPU);
  auto [mean, std] = ws.train_feature_statistics();
  ASSERT_EQ(mean.size(), static_cast<std::size_t>(ws.feature_dim()));
  auto buffers = agent.model()->causal->named_buffers();
  auto stored_mean = buffers["target_mean"], stored_std = buffers["target_std"];
  ASSERT_EQ(stored_mean.numel(), ws.feature_dim());
  for (int d = 0; d < ws.feature_dim(); d += 7) {
    EXPECT_FLOAT_EQ(stored_mean[d].item<float>(), mean[static_cast<std::size_t>(d)]);
    EXPECT_FLOAT_EQ(stored_std[d].item<float>(),
                    std::max(std[static_cast<std::size_t>(d)],
                             static_cast<float>(models::CausalModuleImpl::kMinTargetStd)));
  }
  // Standardised with these statistics the train views have mean ~0 and variance ~1.
  const auto& f = *ws.features;
  std::set<std::string> scans;
  for (const auto& ep : ws.train_episodes) scans.insert(ep.scan);
  double sum = 0, sum_sq = 0;
  std::size_t n = 0;
  const int d = 3;
  for (std::size_t row = 0; row < f.size(); ++row) {
    if (!scans.count(f.scan(row))) continue;
    for (int v = 0; v < data::FeatureStore::kViews; ++v, ++n) {
      const double x = (f.row(row)[v * f.dim() + d] - mean[d]) / std[d];
      sum += x, sum_sq += x * x;
    }
  }
  EXPECT_NEAR(sum / n, 0.0, 1e-3);
  EXPECT_NEAR(sum_sq / n, 1.0, 1e-3);
}
