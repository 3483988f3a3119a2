// EnvDrop's speaker (agent.kind "envdrop_speaker") on a tiny synthetic world: the shapes of the
// route encoding, packed-like bidirectional encoding (a route's context does not depend on
// longer batch mates), teacher-forced loss falls, greedy decoding never writes <UNK> and stops
// at 120 tokens, and the trainer validates it by BLEU and writes instructions.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "../common/tiny_world.hpp"
#include "vln/agents/agent.hpp"
#include "vln/agents/envdrop/env_dropout.hpp"
#include "vln/agents/envdrop/envdrop_agent.hpp"
#include "vln/agents/envdrop/envdrop_beam.hpp"
#include "vln/agents/envdrop/envdrop_speaker_agent.hpp"
#include "vln/agents/registry.hpp"
#include "vln/core/error.hpp"
#include "vln/data/dataset.hpp"
#include "vln/decode/decode.hpp"
#include "vln/decode/pragmatic.hpp"
#include "vln/decode/speaker_run.hpp"
#include "vln/geom/angles.hpp"
#include "vln/train/trainer.hpp"

namespace fs = std::filesystem;
using namespace vln;

namespace {

class EnvDropSpeakerTinyWorld : public ::testing::Test {
 protected:
  static recipe::Recipe recipe(std::vector<std::string> extra = {}) {
    std::vector<std::string> sets = {"data.dir=\"" + vln::test::tiny_world() + "\"",
                                     "data.features=synthetic",
                                     "agent.kind=envdrop_speaker",
                                     "model.word_embedding=16",
                                     "model.hidden=32",
                                     "train.batch_size=8",
                                     "tokenizer.min_count=1",
                                     "model.dropout=0",
                                     "model.feature_dropout=0",
                                     "train.lr=0.01"};
    sets.insert(sets.end(), extra.begin(), extra.end());
    return recipe::parse_recipe(nlohmann::json::object(), "test", sets);
  }

  static std::vector<const data::Episode*> batch(const agents::Workspace& ws, std::size_t n,
                                                 std::size_t offset = 0) {
    std::vector<const data::Episode*> out;
    for (std::size_t i = offset; i < offset + n && i < ws.train_episodes.size(); ++i)
      out.push_back(&ws.train_episodes[i]);
    return out;
  }

  // A few Adam steps cycling over the first three batches; the loss of the first batch before
  // and after them (dropout is 0, so both are exact).
  static std::pair<double, double> train(agents::Agent& agent, const agents::Workspace& ws,
                                         int iters) {
    auto loss_of_first = [&] { return agent.train_step(batch(ws, 8), false).total.item<double>(); };
    const double before = loss_of_first();
    for (int it = 0; it < iters; ++it) {
      auto losses = agent.train_step(batch(ws, 8, (static_cast<std::size_t>(it) % 3) * 8), false);
      for (auto& o : agent.optimizers()) o.optimizer->zero_grad();
      losses.total.backward();
      for (auto& o : agent.optimizers()) o.optimizer->step();
    }
    return {before, loss_of_first()};
  }

  static torch::Tensor projection_bias(agents::EnvDropSpeakerAgent& agent) {
    for (const auto& p : agent.model()->named_parameters())
      if (p.key() == "decoder.projection.bias") return p.value();
    ADD_FAILURE() << "no decoder.projection.bias";
    return {};
  }
};

TEST_F(EnvDropSpeakerTinyWorld, FactoryBuildsTheSpeakerAndRefusesWhatItDoesNotHave) {
  agents::Workspace ws(recipe());
  auto agent = agents::make_agent(ws, torch::kCPU);
  EXPECT_EQ(agent->kind(), "envdrop_speaker");
  EXPECT_EQ(agent->produces(), agents::Produces::kInstructions);
  EXPECT_THROW(agent->decode(batch(ws, 2), {}), DataError);
  EXPECT_THROW(agent->describe(batch(ws, 2), {"beam", 4}), DataError);
  agents::Workspace causal_ws(recipe({"causal.enabled=true", "causal.attach=candidate"}));
  try {
    agents::make_agent(causal_ws, torch::kCPU);
    FAIL() << "accepted causal.attach candidate";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("causal.attach"), std::string::npos) << e.what();
  }
}

TEST_F(EnvDropSpeakerTinyWorld, RouteAndEncodingHaveTheReferenceShapes) {
  agents::Workspace ws(recipe());
  agents::EnvDropSpeakerAgent agent(ws, torch::kCPU);
  auto episodes = batch(ws, 5);
  auto route = agent.read_routes(episodes);
  std::int64_t longest = 0;
  for (std::size_t i = 0; i < episodes.size(); ++i) {
    const auto steps = static_cast<std::int64_t>(episodes[i]->path.size());
    longest = std::max(longest, steps);
    EXPECT_EQ(route.lengths[static_cast<std::int64_t>(i)].item<std::int64_t>(), steps);
    // The STOP step's row is zero; every move's row is not.
    const auto rows = route.candidates[static_cast<std::int64_t>(i)];
    EXPECT_EQ(rows[steps - 1].abs().sum().item<double>(), 0.0);
    for (std::int64_t t = 0; t + 1 < steps; ++t) EXPECT_GT(rows[t].abs().sum().item<double>(), 0);
  }
  const auto row_dim = ws.feature_dim() + 128;
  EXPECT_EQ(route.candidates.sizes(), (std::vector<std::int64_t>{5, longest, row_dim}));
  EXPECT_EQ(route.views.sizes(),
            (std::vector<std::int64_t>{5, longest, geom::kViewCount, row_dim}));
  auto encoded = agent.model()->encoder->forward(route);
  EXPECT_EQ(encoded.context.sizes(), (std::vector<std::int64_t>{5, longest, 32}));
  EXPECT_EQ(encoded.attended.sizes(), (std::vector<std::int64_t>{5, longest, row_dim}));
  EXPECT_TRUE(
      encoded.pad_mask.equal(torch::arange(longest).unsqueeze(0).ge(route.lengths.unsqueeze(1))));
  auto words = torch::ones({5, 7}, torch::kLong);
  auto step = agent.model()->decoder->forward(words, encoded);
  EXPECT_EQ(step.logits.sizes(), (std::vector<std::int64_t>{
                                     5, 7, static_cast<std::int64_t>(ws.tokenizer->vocab_size())}));
  EXPECT_EQ(step.h.sizes(), (std::vector<std::int64_t>{1, 5, 32}));
}

TEST_F(EnvDropSpeakerTinyWorld, ARoutesContextDoesNotDependOnLongerBatchMates) {
  agents::Workspace ws(recipe());
  agents::EnvDropSpeakerAgent agent(ws, torch::kCPU);
  agent.model()->eval();
  torch::NoGradGuard no_grad;
  auto all = batch(ws, 24);
  const data::Episode *shortest = all[0], *longest = all[0];
  for (const auto* ep : all) {
    if (ep->path.size() < shortest->path.size()) shortest = ep;
    if (ep->path.size() > longest->path.size()) longest = ep;
  }
  ASSERT_LT(shortest->path.size(), longest->path.size());
  auto alone = agent.model()->encoder->forward(agent.read_routes({shortest}));
  auto padded = agent.model()->encoder->forward(agent.read_routes({shortest, longest}));
  const auto steps = static_cast<std::int64_t>(shortest->path.size());
  EXPECT_TRUE(torch::allclose(alone.context[0], padded.context[0].narrow(0, 0, steps), 1e-5, 1e-6));
  EXPECT_EQ(
      padded.context[0].narrow(0, steps, padded.context.size(1) - steps).abs().sum().item<double>(),
      0.0);
}

TEST_F(EnvDropSpeakerTinyWorld, TeacherForcedLossStartsNearUniformFallsAndReachesBothHalves) {
  agents::Workspace ws(recipe());
  agents::EnvDropSpeakerAgent agent(ws, torch::kCPU);
  auto losses = agent.train_step(batch(ws, 8), false);
  ASSERT_EQ(losses.terms.size(), 1u);
  EXPECT_EQ(losses.terms[0].first, "ce");
  const double uniform = std::log(ws.tokenizer->vocab_size());
  EXPECT_NEAR(losses.total.item<double>(), uniform, 0.3 * uniform);  // a mean per token
  losses.total.backward();
  double encoder = 0, decoder = 0;
  for (const auto& p : agent.model()->named_parameters()) {
    if (!p.value().grad().defined()) continue;
    (p.key().rfind("encoder", 0) == 0 ? encoder : decoder) +=
        p.value().grad().abs().sum().item<double>();
  }
  EXPECT_GT(encoder, 0);
  EXPECT_GT(decoder, 0);
  for (auto& o : agent.optimizers()) o.optimizer->zero_grad();
  auto [first, last] = train(agent, ws, 60);  // a mean per token: slower than a sum
  EXPECT_LT(last, 0.7 * first) << "first " << first << " last " << last;
}

// EnvDrop's shrink: a leading <BOS> dropped, the words up to <EOS>, none when <EOS> never came.
TEST(SpeakerDecodingRule, EnvDropShrinksAndSpeakerFollowerKeeps) {
  recipe::Recipe recipe;
  recipe.speaker_rule = recipe::SpeakerRule::kReference;
  const auto tokenizer = data::WordTokenizer::build({"walk left walk left"}, 1);
  const auto bos = tokenizer.bos_id();
  const auto envdrop =
      agents::speaker_decoding_rule(recipe, tokenizer, agents::SpeakerCodeBase::kEnvDrop);
  EXPECT_EQ(envdrop.forbidden, std::vector<std::int64_t>{tokenizer.unk_id()});
  using Ids = std::vector<std::int64_t>;
  EXPECT_EQ(agents::finish_instruction({bos, 4, 5}, true, envdrop), (Ids{4, 5}));
  EXPECT_EQ(agents::finish_instruction({4, bos, 0}, true, envdrop), (Ids{4, bos, 0}));
  EXPECT_EQ(agents::finish_instruction({4, 5}, false, envdrop), Ids{});
  const auto follower =
      agents::speaker_decoding_rule(recipe, tokenizer, agents::SpeakerCodeBase::kSpeakerFollower);
  EXPECT_TRUE(follower.forbidden.empty());
  EXPECT_EQ(agents::finish_instruction({bos, 4}, false, follower), (Ids{bos, 4}));
  recipe.speaker_rule = recipe::SpeakerRule::kStrict;
  const auto strict =
      agents::speaker_decoding_rule(recipe, tokenizer, agents::SpeakerCodeBase::kEnvDrop);
  EXPECT_EQ(strict.forbidden, (Ids{tokenizer.unk_id(), tokenizer.pad_id(), bos}));
  EXPECT_EQ(agents::finish_instruction({4, 5}, false, strict), (Ids{4, 5}));
  // Speaker-Follower's start token is the word at id 3: strict does not forbid a word.
  const data::WordTokenizer sf({"<PAD>", "<UNK>", "<EOS>", "the", "walk"}, "sf",
                               data::VocabularyConvention::kSpeakerFollower);
  EXPECT_EQ(agents::speaker_decoding_rule(recipe, sf, agents::SpeakerCodeBase::kSpeakerFollower)
                .forbidden,
            (Ids{sf.unk_id(), sf.pad_id()}));
}

// EnvDrop's infer_batch masks only <UNK>; its shrink empties an instruction without <EOS>.
TEST_F(EnvDropSpeakerTinyWorld, GreedyAsEnvDropMasksOnlyUnkAndShrinksUnfinishedToEmpty) {
  agents::Workspace ws(recipe());
  agents::EnvDropSpeakerAgent agent(ws, torch::kCPU);
  {
    torch::NoGradGuard no_grad;
    auto bias = projection_bias(agent);
    bias[ws.tokenizer->unk_id()] = 1e4;   // the model's favourite word is <UNK> ...
    bias[ws.tokenizer->bos_id()] = 1e3;   // ... then <BOS> ...
    bias[ws.tokenizer->eos_id()] = -1e4;  // ... and it never wants to stop
  }
  const auto rows = agent.generate(batch(ws, 4));
  ASSERT_EQ(rows.size(), 4u);
  for (const auto& row : rows) {
    EXPECT_FALSE(row.ended);
    ASSERT_EQ(row.ids.size(), static_cast<std::size_t>(agents::EnvDropSpeakerAgent::kMaxDecode));
    for (auto id : row.ids) EXPECT_EQ(id, ws.tokenizer->bos_id());  // allowed, as in EnvDrop
  }
  for (const auto& words : agent.describe(batch(ws, 4), {})) EXPECT_TRUE(words.empty());
}

TEST_F(EnvDropSpeakerTinyWorld, StrictRuleNeverWritesSpecialsAndKeepsUnfinishedWords) {
  agents::Workspace ws(recipe({"decode.speaker_rule=strict"}));
  agents::EnvDropSpeakerAgent agent(ws, torch::kCPU);
  {
    torch::NoGradGuard no_grad;
    auto bias = projection_bias(agent);
    bias[ws.tokenizer->unk_id()] = 1e4;
    bias[ws.tokenizer->pad_id()] = 1e4;
    bias[ws.tokenizer->bos_id()] = 1e4;
    bias[ws.tokenizer->eos_id()] = -1e4;
  }
  const auto rows = agent.generate(batch(ws, 4));
  for (const auto& row : rows) {
    ASSERT_EQ(row.ids.size(), static_cast<std::size_t>(agents::EnvDropSpeakerAgent::kMaxDecode));
    for (auto id : row.ids) {
      EXPECT_NE(id, ws.tokenizer->unk_id());
      EXPECT_NE(id, ws.tokenizer->pad_id());
      EXPECT_NE(id, ws.tokenizer->bos_id());
    }
  }
  for (const auto& words : agent.describe(batch(ws, 4), {}))
    EXPECT_EQ(words.size(), static_cast<std::size_t>(agents::EnvDropSpeakerAgent::kMaxDecode));
}

// A speaker trained briefly rarely ends within 120 words; the strict rule keeps those words.
TEST_F(EnvDropSpeakerTinyWorld, TrainedGreedyDecodingWritesInstructions) {
  agents::Workspace ws(recipe({"decode.speaker_rule=strict"}));
  agents::EnvDropSpeakerAgent agent(ws, torch::kCPU);
  train(agent, ws, 40);
  const auto episodes = batch(ws, 8);
  const auto words = agent.describe(episodes, {});
  ASSERT_EQ(words.size(), 8u);
  std::size_t nonempty = 0;
  for (const auto& sentence : words) {
    nonempty += !sentence.empty();
    for (const auto& w : sentence) EXPECT_NE(w, "<UNK>");
  }
  EXPECT_GE(nonempty, 6u);
}

TEST_F(EnvDropSpeakerTinyWorld, TrainerSelectsByBleuAndTheRunWritesInstructions) {
  const auto run = (fs::temp_directory_path() / "vln_envdrop_speaker_run").string();
  fs::remove_all(run);
  train::TrainOptions options;
  options.run_dir = run;
  options.progress = false;
  auto summary = train::train_run(
      recipe({"train.iters=6", "train.val_interval=3", "data.val_splits=[\"val_unseen\"]"}),
      options);
  EXPECT_EQ(summary.iterations, 6);
  EXPECT_GE(summary.best_bleu, 0.0);
  EXPECT_TRUE(fs::exists(run + "/checkpoints/best_val_unseen.pt"));
  auto evaluation = decode::evaluate_speaker_run(run, "val_unseen", "best", "", {}, false);
  EXPECT_GT(evaluation.paths_scored, 0);
  EXPECT_TRUE(fs::exists(evaluation.instructions_path));
  fs::remove_all(run);
}

// Validation NLL: near uniform untrained, the same in eval mode whatever the batch mates (no
// dropout), and the trainer keeps the lowest one's checkpoint through a resume.
TEST_F(EnvDropSpeakerTinyWorld, TrainerKeepsTheLowestValidationNllCheckpointThroughAResume) {
  agents::Workspace ws(recipe());
  agents::EnvDropSpeakerAgent agent(ws, torch::kCPU);
  const auto episodes = batch(ws, 8);
  const auto all = agent.instruction_nll(episodes);
  ASSERT_TRUE(all.has_value());
  ASSERT_GT(all->tokens, 0);
  const double uniform = std::log(ws.tokenizer->vocab_size());
  EXPECT_NEAR(all->sum / static_cast<double>(all->tokens), uniform, 0.3 * uniform);
  const auto first = agent.instruction_nll({episodes.begin(), episodes.begin() + 3});
  const auto rest = agent.instruction_nll({episodes.begin() + 3, episodes.end()});
  EXPECT_EQ(first->tokens + rest->tokens, all->tokens);
  EXPECT_NEAR(first->sum + rest->sum, all->sum, 1e-3 * all->sum);

  auto train_to = [&](const std::string& run, std::int64_t stop_after, bool resume) {
    train::TrainOptions options;
    options.run_dir = run;
    options.progress = false;
    options.stop_after = stop_after;
    options.resume = resume;
    train::train_run(
        recipe({"train.iters=6", "train.val_interval=2", "data.val_splits=[\"val_unseen\"]"}),
        options);
  };
  auto closing = [](const std::string& run) {
    nlohmann::json out, nll = nlohmann::json::array();
    std::ifstream in(run + "/log.jsonl");
    for (std::string line; std::getline(in, line);) {
      auto j = nlohmann::json::parse(line);
      if (j.value("type", "") == "val") nll.push_back({j["iter"], j["nll"]});
      if (j.value("type", "") == "selection") out = j["best_loss"];
    }
    out["logged"] = nll;
    return out;
  };
  const auto whole = (fs::temp_directory_path() / "vln_envdrop_speaker_nll").string();
  const auto split = whole + "_resumed";
  fs::remove_all(whole);
  fs::remove_all(split);
  train_to(whole, -1, false);
  train_to(split, 4, false);
  train_to(split, -1, true);
  const auto record = closing(whole);
  ASSERT_EQ(record["logged"].size(), 3u) << record;
  double lowest = 1e300;
  std::int64_t at = 0;
  for (const auto& entry : record["logged"]) {
    EXPECT_GT(entry[1].get<double>(), 0.0);
    if (entry[1].get<double>() < lowest) lowest = entry[1].get<double>(), at = entry[0];
  }
  EXPECT_EQ(record["iteration"].get<std::int64_t>(), at);
  EXPECT_DOUBLE_EQ(record["nll"].get<double>(), lowest);
  EXPECT_TRUE(fs::exists(whole + "/checkpoints/best_val_unseen_loss.pt"));
  const auto resumed = closing(split);
  EXPECT_EQ(resumed["iteration"], record["iteration"]);
  EXPECT_DOUBLE_EQ(resumed["nll"].get<double>(), lowest);
  fs::remove_all(whole);
  fs::remove_all(split);
}

TEST_F(EnvDropSpeakerTinyWorld, CausalModuleOnTheAttendedViewAddsATermThatReachesTheEncoder) {
  agents::Workspace ws(recipe({"causal.enabled=true", "causal.attach=attended_view"}));
  agents::EnvDropSpeakerAgent agent(ws, torch::kCPU);
  auto losses = agent.train_step(batch(ws, 8), true);
  ASSERT_EQ(losses.terms.size(), 2u);
  EXPECT_EQ(losses.terms[1].first, "causal");
  EXPECT_GT(losses.terms[1].second.item<double>(), 0.0);
  EXPECT_GT(losses.stats["causal_transitions"].get<std::int64_t>(), 0);
  EXPECT_TRUE(losses.stats.contains("causal_grad_ratio"));
  agent.model()->zero_grad();
  losses.terms[1].second.backward();
  double encoder = 0;
  for (const auto& p : agent.model()->named_parameters())
    if (p.key().rfind("encoder", 0) == 0 && p.value().grad().defined())
      encoder += p.value().grad().abs().sum().item<double>();
  EXPECT_GT(encoder, 0);
}

// ---- Environmental dropout (digest 6.5) -----------------------------------------------------

TEST(EnvironmentDropout, MaskValuesAreZeroOrTheInverseKeepProbability) {
  agents::EnvironmentDropout drop(4096, 0.4, agents::MaskScope::kBatch, 7);
  const auto& m = drop.mask("scanA", "v1");
  const auto kept = m.gt(0);
  EXPECT_TRUE(torch::allclose(m.masked_select(kept),
                              torch::full({kept.sum().item<std::int64_t>()}, 1.0f / 0.6f)));
  const double dropped = 1.0 - kept.to(torch::kDouble).mean().item<double>();
  EXPECT_NEAR(dropped, 0.4, 0.05);
}

TEST(EnvironmentDropout, ScopesShareTheMaskAsNamedAndRolloutsDiffer) {
  using agents::MaskScope;
  auto same = [](const torch::Tensor& a, const torch::Tensor& b) { return a.equal(b); };
  agents::EnvironmentDropout batch(256, 0.4, MaskScope::kBatch, 1);
  EXPECT_TRUE(same(batch.mask("A", "v1"), batch.mask("B", "v2")));  // one mask per rollout
  EXPECT_EQ(batch.drawn(), 1u);
  agents::EnvironmentDropout scan(256, 0.4, MaskScope::kScan, 1);
  EXPECT_TRUE(same(scan.mask("A", "v1"), scan.mask("A", "v2")));
  EXPECT_FALSE(same(scan.mask("A", "v1"), scan.mask("B", "v1")));
  agents::EnvironmentDropout viewpoint(256, 0.4, MaskScope::kViewpoint, 1);
  EXPECT_TRUE(same(viewpoint.mask("A", "v1"), viewpoint.mask("A", "v1")));
  EXPECT_FALSE(same(viewpoint.mask("A", "v1"), viewpoint.mask("A", "v2")));
  EXPECT_FALSE(same(viewpoint.mask("A", "v1"), viewpoint.mask("B", "v1")));
  // Another rollout (seed) draws another mask; the same seed the same one, in any order.
  agents::EnvironmentDropout next(256, 0.4, MaskScope::kBatch, 2);
  EXPECT_FALSE(same(batch.mask("A", "v1"), next.mask("A", "v1")));
  agents::EnvironmentDropout again(256, 0.4, MaskScope::kScan, 1);
  again.mask("B", "v9");
  EXPECT_TRUE(same(again.mask("A", "v5"), scan.mask("A", "v1")));
}

TEST_F(EnvDropSpeakerTinyWorld, RouteMasksAreOneMaskAlongTheRouteAndTheSpeakerReadsThem) {
  agents::Workspace ws(recipe());
  agents::EnvDropSpeakerAgent agent(ws, torch::kCPU);
  auto episodes = batch(ws, 4);
  const auto dim = ws.feature_dim();
  agents::EnvironmentDropout drop(dim, 0.4, agents::MaskScope::kBatch, 3);
  const auto masks = agents::route_masks(drop, episodes);
  ASSERT_EQ(masks.dim(), 3);
  EXPECT_EQ(masks.size(0), 4);
  EXPECT_EQ(masks.size(2), dim);
  const auto first = masks[0][0];
  for (std::int64_t b = 0; b < masks.size(0); ++b)  // every step of every route: one mask
    for (std::int64_t t = 0; t < masks.size(1); ++t) EXPECT_TRUE(masks[b][t].equal(first));
  agents::EnvironmentDropout per_viewpoint(dim, 0.4, agents::MaskScope::kViewpoint, 3);
  const auto along = agents::route_masks(per_viewpoint, episodes);
  EXPECT_FALSE(along[0][0].equal(along[0][1]));  // the route's first two viewpoints differ
  // The encoder applies the mask instead of feature dropout: an all-ones mask is no mask (eval
  // mode), the drawn mask changes the encoding, and generation under it is deterministic.
  agent.model()->eval();
  torch::NoGradGuard no_grad;
  const auto route = agent.read_routes(episodes);
  const auto plain = agent.model()->encoder->forward(route).context;
  const auto ones = agent.model()->encoder->forward(route, torch::ones_like(masks)).context;
  const auto masked = agent.model()->encoder->forward(route, masks).context;
  EXPECT_TRUE(torch::allclose(plain, ones));
  EXPECT_FALSE(torch::allclose(plain, masked));
  EXPECT_EQ(agent.generate(episodes, masks), agent.generate(episodes, masks));
}

// ---- Back-translation with environmental dropout (digest 6.5) -------------------------------

recipe::Recipe listener_recipe(std::vector<std::string> extra = {}) {
  std::vector<std::string> sets = {"data.dir=\"" + vln::test::tiny_world() + "\"",
                                   "data.features=synthetic",
                                   "agent.kind=envdrop",
                                   "model.word_embedding=16",
                                   "model.action_embedding=8",
                                   "model.hidden=24",
                                   "train.batch_size=4",
                                   "train.max_episode_len=6",
                                   "train.optimizer=rmsprop",
                                   "train.weight_decay=0",
                                   "tokenizer.min_count=1",
                                   "model.dropout=0",
                                   "model.feature_dropout=0",
                                   "data.val_splits=[\"val_unseen\"]"};
  sets.insert(sets.end(), extra.begin(), extra.end());
  return recipe::parse_recipe(nlohmann::json::object(), "test", sets);
}

TEST_F(EnvDropSpeakerTinyWorld, ListenerRolloutReadsOneEnvironmentalMaskPerScopeAndRollout) {
  agents::Workspace ws(listener_recipe());
  agents::EnvDropAgent agent(ws, torch::kCPU);
  sim::PanoramicEnv env(std::make_shared<const sim::PanoramaCache>(ws.nav_cache), ws.features.get(),
                        8);
  auto episodes = batch(ws, 4);
  const auto dim = ws.feature_dim();
  const auto plain = agent.rollout(env, episodes, recipe::Feedback::kTeacher);
  EXPECT_TRUE(plain.environment_masks.empty());
  agents::EnvironmentDropout first(dim, 0.4, agents::MaskScope::kBatch, 11);
  agent.set_environment_dropout(&first);
  const auto a = agent.rollout(env, episodes, recipe::Feedback::kTeacher);
  ASSERT_GE(a.environment_masks.size(), 2u);
  const auto reference = first.mask("", "");
  for (const auto& step : a.environment_masks)  // every agent, every step: the one mask
    for (std::int64_t b = 0; b < step.size(0); ++b) EXPECT_TRUE(step[b].equal(reference));
  EXPECT_GT(std::abs(a.ml_loss.item<double>() - plain.ml_loss.item<double>()), 1e-6);
  agents::EnvironmentDropout second(dim, 0.4, agents::MaskScope::kBatch, 12);
  agent.set_environment_dropout(&second);
  const auto b = agent.rollout(env, episodes, recipe::Feedback::kTeacher);
  EXPECT_FALSE(b.environment_masks[0][0].equal(reference));  // another rollout, another mask
  agents::EnvironmentDropout per_viewpoint(dim, 0.4, agents::MaskScope::kViewpoint, 11);
  agent.set_environment_dropout(&per_viewpoint);
  const auto c = agent.rollout(env, episodes, recipe::Feedback::kTeacher);
  EXPECT_FALSE(c.environment_masks[0][0].equal(c.environment_masks[1][0]));  // it moved
  EXPECT_TRUE(
      c.environment_masks[0][0].equal(per_viewpoint.mask(episodes[0]->scan, episodes[0]->path[0])));
  agent.set_environment_dropout(nullptr);
}

std::vector<nlohmann::json> train_records(const std::string& dir) {
  std::vector<nlohmann::json> out;
  std::ifstream in(dir + "/log.jsonl");
  for (std::string line; std::getline(in, line);) {
    auto j = nlohmann::json::parse(line);
    if (j.value("type", "") == "train") out.push_back(j);
  }
  return out;
}

TEST_F(EnvDropSpeakerTinyWorld, BackTranslationTrainsFourRolloutsAndResumesLikeAnUninterruptedRun) {
  const auto tmp = fs::temp_directory_path() / ("vln_envdrop_bt_" + std::to_string(::getpid()));
  fs::remove_all(tmp);
  train::TrainOptions options;
  options.progress = false;
  options.run_dir = (tmp / "speaker").string();
  train::train_run(
      recipe({"train.iters=2", "train.val_interval=2", "data.val_splits=[\"val_unseen\"]"}),
      options);
  const auto bt =
      listener_recipe({"train.feedback=sample", "train.iters=4", "train.val_interval=2",
                       "back_translation.speaker_run=\"" + options.run_dir + "\"",
                       "data.augmentation=\"" + vln::test::tiny_world() + "/R2R_aug_paths.json\"",
                       "model.feature_dropout=0.4", "back_translation.mask_scope=scan"});
  options.run_dir = (tmp / "whole").string();
  train::train_run(bt, options);
  options.run_dir = (tmp / "resumed").string();
  options.stop_after = 2;
  EXPECT_EQ(train::train_run(bt, options).iterations, 2);
  options.stop_after = -1;
  options.resume = true;
  EXPECT_EQ(train::train_run(bt, options).iterations, 4);
  const auto whole = train_records((tmp / "whole").string());
  const auto resumed = train_records((tmp / "resumed").string());
  ASSERT_EQ(whole.size(), 4u);
  ASSERT_EQ(resumed.size(), 4u);
  for (std::size_t i = 0; i < whole.size(); ++i) {
    EXPECT_EQ(whole[i]["terms"], nlohmann::json({"il", "rl", "bt_il", "bt_rl"}));
    EXPECT_EQ(whole[i]["loss_total"], resumed[i]["loss_total"]) << "iteration " << i + 1;
    EXPECT_EQ(whole[i]["loss_bt_il"], resumed[i]["loss_bt_il"]) << "iteration " << i + 1;
  }
  // A speaker of another kind is refused naming the key.
  auto wrong = bt;
  wrong.resolved["back_translation"]["speaker_run"] = (tmp / "whole").string();
  wrong.back_translation.speaker_run = (tmp / "whole").string();
  options.run_dir = (tmp / "wrong").string();
  options.resume = false;
  try {
    train::train_run(wrong, options);
    FAIL() << "accepted a listener run as the speaker";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("back_translation.speaker_run"), std::string::npos)
        << e.what();
  }
  fs::remove_all(tmp);
}

TEST_F(EnvDropSpeakerTinyWorld, BackTranslationStartsFromTheListenerRunAndRefusesAnotherShape) {
  const auto tmp =
      fs::temp_directory_path() / ("vln_envdrop_bt_init_" + std::to_string(::getpid()));
  fs::remove_all(tmp);
  train::TrainOptions options;
  options.progress = false;
  auto run = [&](const recipe::Recipe& r, const std::string& name) {
    options.run_dir = (tmp / name).string();
    train::train_run(r, options);
    return options.run_dir;
  };
  const auto speaker =
      run(recipe({"train.iters=2", "train.val_interval=2", "data.val_splits=[\"val_unseen\"]"}),
          "speaker");
  const auto listener = run(listener_recipe({"train.iters=6", "train.val_interval=6"}), "listener");
  auto bt = [&](std::vector<std::string> extra) {
    extra.insert(extra.end(),
                 {"train.iters=1", "train.val_interval=1",
                  "back_translation.speaker_run=\"" + speaker + "\"",
                  "data.augmentation=\"" + vln::test::tiny_world() + "/R2R_aug_paths.json\""});
    return listener_recipe(extra);
  };
  const auto scratch = train_records(run(bt({}), "scratch"));
  const auto started =
      train_records(run(bt({"back_translation.listener_run=\"" + listener + "\""}), "started"));
  ASSERT_EQ(scratch.size(), 1u);
  ASSERT_EQ(started.size(), 1u);
  // The same seed, batch and masks: only the starting weights differ.
  EXPECT_NE(scratch[0]["loss_il"], started[0]["loss_il"]);
  try {
    run(bt({"model.hidden=32", "back_translation.listener_run=\"" + listener + "\""}), "wrong");
    FAIL() << "accepted a listener run of another size";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("back_translation.listener_run"), std::string::npos)
        << e.what();
  }
  fs::remove_all(tmp);
}

// ---- Beam search for the listener -------------------------------------------------------------

std::vector<std::string> distinct_viewpoints(const eval::AgentResult& result) {
  std::vector<std::string> out;
  for (const auto& point : result.trajectory)
    if (out.empty() || out.back() != point.viewpoint) out.push_back(point.viewpoint);
  return out;
}

TEST_F(EnvDropSpeakerTinyWorld, ListenerBeamOfOneIsGreedyAndWiderBeamsNeverScoreWorse) {
  agents::Workspace ws(listener_recipe({"train.lr=0.005"}));
  agents::EnvDropAgent agent(ws, torch::kCPU);
  for (int it = 0; it < 20; ++it) {
    auto losses = agent.train_step(batch(ws, 4, (static_cast<std::size_t>(it) % 4) * 4), false);
    for (auto& o : agent.optimizers()) o.optimizer->zero_grad();
    losses.total.backward();
    for (auto& o : agent.optimizers()) o.optimizer->step();
  }
  const auto episodes = batch(ws, 4, 16);
  const auto greedy = agent.decode(episodes, {});
  const auto beam1 = agent.decode(episodes, {"beam", 1});
  ASSERT_EQ(greedy.size(), beam1.size());
  for (std::size_t i = 0; i < greedy.size(); ++i)
    EXPECT_EQ(distinct_viewpoints(greedy[i]), distinct_viewpoints(beam1[i])) << i;
  agent.model()->eval();
  agents::EnvDropBeamOptions one, wide;
  one.max_steps = wide.max_steps = ws.recipe.max_episode_len;
  wide.beam_size = 4;
  const auto narrow_routes = agents::envdrop_beam_search(agent, ws, episodes, one);
  const auto wide_routes = agents::envdrop_beam_search(agent, ws, episodes, wide);
  for (std::size_t i = 0; i < episodes.size(); ++i) {
    ASSERT_FALSE(wide_routes[i].empty());
    EXPECT_LE(wide_routes[i].size(), 4u);
    // 1e-5: the same route scored in batches of other compositions differs by float rounding
    // (a packed encoder's per-step GEMMs run over however many rows are still running).
    EXPECT_GE(wide_routes[i].front().log_prob, narrow_routes[i].front().log_prob - 1e-5) << i;
    EXPECT_LE(wide_routes[i].front().log_prob, 0.0);
  }
  // beam_submit: no route comes back to a viewpoint it left.
  const auto submit = agent.decode(episodes, {"beam_submit", 4});
  for (const auto& result : submit) {
    auto seen = distinct_viewpoints(result);
    std::sort(seen.begin(), seen.end());
    EXPECT_EQ(std::adjacent_find(seen.begin(), seen.end()), seen.end()) << result.instr_id;
  }
  EXPECT_THROW(agent.decode(episodes, {"state_factored", 4}), DataError);
}

// Pragmatic inference with EnvDrop's listener and speaker: lambda 0 is the beam's best route;
// another lambda picks among the same candidates.
TEST_F(EnvDropSpeakerTinyWorld, PragmaticRescoringOfTheListenersBeamUsesTheEnvDropSpeaker) {
  const auto tmp = fs::temp_directory_path() / ("vln_envdrop_prag_" + std::to_string(::getpid()));
  fs::remove_all(tmp);
  train::TrainOptions options;
  options.progress = false;
  options.run_dir = (tmp / "speaker").string();
  train::train_run(
      recipe({"train.iters=4", "train.val_interval=4", "data.val_splits=[\"val_unseen\"]"}),
      options);
  const auto speaker = options.run_dir;
  options.run_dir = (tmp / "listener").string();
  train::train_run(listener_recipe({"train.iters=6", "train.val_interval=6"}), options);
  const auto episodes = data::Dataset(vln::test::tiny_world()).load_episodes("val_unseen");
  decode::PragmaticOptions pragmatic;
  pragmatic.search = {"beam", 3};
  pragmatic.speaker_run = speaker;
  pragmatic.lambda = 0.0;
  const auto by_listener = decode::decode_pragmatic(options.run_dir, "best", "val_unseen", episodes,
                                                    pragmatic, "", "", false);
  const auto beam =
      decode::decode_run(options.run_dir, episodes, "best", "", "", false, "", {"beam", 3});
  ASSERT_EQ(by_listener.results.size(), beam.results.size());
  for (std::size_t i = 0; i < beam.results.size(); ++i)
    EXPECT_EQ(distinct_viewpoints(by_listener.results[i]), distinct_viewpoints(beam.results[i]))
        << i;
  pragmatic.lambda = 0.95;
  const auto rescored = decode::decode_pragmatic(options.run_dir, "best", "val_unseen", episodes,
                                                 pragmatic, "", "", false);
  EXPECT_EQ(rescored.results.size(), episodes.size());
  EXPECT_GT(rescored.choice["sigma_speaker"].get<double>(), 0.0);
  pragmatic.search = {"state_factored", 3};
  EXPECT_THROW(decode::decode_pragmatic(options.run_dir, "best", "val_unseen", episodes, pragmatic,
                                        "", "", false),
               DataError);
  fs::remove_all(tmp);
}

}  // namespace
