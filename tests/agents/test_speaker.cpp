// The Speaker-Follower speaker (agent.kind "speaker") on a tiny synthetic world: reading routes
// through the panoramic environment, teacher-forced NLL and its gradients, training lowers the
// loss, greedy and beam decoding (K = 1 equals greedy, wider beams never score worse), and the
// speaker score s_S of pragmatic inference.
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
#include "vln/agents/speaker_follower/speaker_agent.hpp"
#include "vln/core/error.hpp"

namespace fs = std::filesystem;
using namespace vln;

namespace {

class SpeakerTinyWorld : public ::testing::Test {
 protected:
  static recipe::Recipe recipe(std::vector<std::string> extra = {}) {
    std::vector<std::string> sets = {"data.dir=\"" + vln::test::tiny_world() + "\"",
                                     "data.features=synthetic",
                                     "agent.kind=speaker",
                                     "model.word_embedding=16",
                                     "model.hidden=32",
                                     "train.batch_size=8",
                                     "tokenizer.min_count=1",
                                     "model.dropout=0",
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

  // A few teacher-forced Adam steps cycling over the first three batches; returns the NLL of
  // the first batch before and after them (dropout is 0, so both are exact).
  static std::pair<double, double> train(agents::Agent& agent, const agents::Workspace& ws,
                                         int iters) {
    auto nll_of_first = [&] { return agent.train_step(batch(ws, 8), false).total.item<double>(); };
    const double before = nll_of_first();
    for (int it = 0; it < iters; ++it) {
      auto losses = agent.train_step(batch(ws, 8, (static_cast<std::size_t>(it) % 3) * 8), false);
      for (auto& o : agent.optimizers()) o.optimizer->zero_grad();
      losses.total.backward();
      for (auto& o : agent.optimizers()) o.optimizer->step();
    }
    return {before, nll_of_first()};
  }

  static std::string join(const std::vector<std::string>& words) {
    std::string out;
    for (const auto& w : words) out += (out.empty() ? "" : " ") + w;
    return out;
  }
};

TEST_F(SpeakerTinyWorld, FactoryBuildsTheSpeakerAndRefusesOtherAttachments) {
  agents::Workspace ws(recipe());
  auto agent = agents::make_agent(ws, torch::kCPU);
  EXPECT_EQ(agent->kind(), "speaker");
  EXPECT_EQ(agent->produces(), agents::Produces::kInstructions);
  EXPECT_THROW(agent->decode(batch(ws, 2), {}), DataError);  // a speaker follows nothing
  agents::Workspace causal_ws(recipe({"causal.enabled=true", "causal.attach=input_feature"}));
  try {
    agents::make_agent(causal_ws, torch::kCPU);
    FAIL() << "accepted causal.attach input_feature";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("causal.attach"), std::string::npos) << e.what();
  }
}

TEST_F(SpeakerTinyWorld, TrainingStepIsTheNllOfTheInstructionWithGradientOnBothHalves) {
  agents::Workspace ws(recipe());
  agents::SpeakerAgent agent(ws, torch::kCPU);
  auto episodes = batch(ws, 4);
  auto losses = agent.train_step(episodes, false);
  ASSERT_EQ(losses.terms.size(), 1u);
  EXPECT_EQ(losses.terms[0].first, "nll");
  const double nll = losses.total.item<double>();
  // An untrained model is near uniform: each word costs about log(vocab).
  std::int64_t words = 0;
  std::size_t longest = 0;
  for (const auto* ep : episodes) {
    words += static_cast<std::int64_t>(agent.targets(ep->instruction).size());
    longest = std::max(longest, agent.targets(ep->instruction).size());
  }
  EXPECT_EQ(losses.stats["words"].get<std::int64_t>(), words);
  const double uniform = std::log(ws.tokenizer->vocab_size());
  EXPECT_GT(nll, 0.5 * uniform * static_cast<double>(longest));
  EXPECT_LT(nll, 2.0 * uniform * static_cast<double>(longest));
  losses.total.backward();
  double encoder = 0, decoder = 0;
  for (const auto& p : agent.modules()[0].module->named_parameters()) {
    if (!p.value().grad().defined()) continue;
    const double mass = p.value().grad().abs().sum().item<double>();
    (p.key().rfind("encoder", 0) == 0 ? encoder : decoder) += mass;
  }
  EXPECT_GT(encoder, 0);  // the route reaches the words
  EXPECT_GT(decoder, 0);
}

// The validation NLL (the negated sum of score()'s log-likelihoods) counts the tokens the
// training step counts, is near uniform untrained, and adds up over batches.
TEST_F(SpeakerTinyWorld, ValidationNllCountsTheTrainingTokensAndAddsUpOverBatches) {
  agents::Workspace ws(recipe());
  agents::SpeakerAgent agent(ws, torch::kCPU);
  auto episodes = batch(ws, 4);
  const auto nll = agent.instruction_nll(episodes);
  ASSERT_TRUE(nll.has_value());
  EXPECT_EQ(nll->tokens, agent.train_step(episodes, false).stats["words"].get<std::int64_t>());
  const double uniform = std::log(ws.tokenizer->vocab_size());
  EXPECT_NEAR(nll->sum / static_cast<double>(nll->tokens), uniform, 0.3 * uniform);
  const auto first = agent.instruction_nll({episodes.begin(), episodes.begin() + 1});
  const auto rest = agent.instruction_nll({episodes.begin() + 1, episodes.end()});
  EXPECT_EQ(first->tokens + rest->tokens, nll->tokens);
  EXPECT_NEAR(first->sum + rest->sum, nll->sum, 1e-4 * nll->sum);
}

TEST_F(SpeakerTinyWorld, RouteThatLeavesTheGraphIsRefusedNamingTheEpisode) {
  agents::Workspace ws(recipe());
  agents::SpeakerAgent agent(ws, torch::kCPU);
  data::Episode bad = ws.train_episodes.front();
  ASSERT_GE(bad.path.size(), 3u);
  std::swap(bad.path[1], bad.path.back());  // the start's neighbour replaced by the goal
  try {
    agent.score({&bad});
    FAIL() << "scored a route that jumps";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find(bad.instr_id), std::string::npos) << e.what();
  }
}

TEST_F(SpeakerTinyWorld, ShortTrainingLowersTheLossAndGreedyWordsComeFromTheVocabulary) {
  agents::Workspace ws(recipe());
  agents::SpeakerAgent agent(ws, torch::kCPU);
  auto [first, last] = train(agent, ws, 60);
  EXPECT_LT(last, 0.6 * first) << "first " << first << " last " << last;
  auto words = agent.describe(batch(ws, 8), {});
  ASSERT_EQ(words.size(), 8u);
  std::size_t nonempty = 0;
  for (const auto& sentence : words) {
    nonempty += !sentence.empty();
    EXPECT_LT(sentence.size(), 80u);
  }
  EXPECT_GE(nonempty, 6u);
}

TEST_F(SpeakerTinyWorld, BeamOfOneIsGreedyAndWiderBeamsNeverScoreWorse) {
  agents::Workspace ws(recipe());
  agents::SpeakerAgent agent(ws, torch::kCPU);
  train(agent, ws, 30);
  auto episodes = batch(ws, 8, 16);
  auto greedy = agent.describe(episodes, {});
  auto beam1 = agent.describe(episodes, {"beam", 1});
  EXPECT_EQ(greedy, beam1);
  auto beam4 = agent.describe(episodes, {"beam", 4});
  // Score each decoded sentence as an instruction of its route: the model's own log-prob.
  auto scored = [&](const std::vector<std::vector<std::string>>& sentences) {
    std::vector<data::Episode> copies;
    for (std::size_t i = 0; i < episodes.size(); ++i) {
      copies.push_back(*episodes[i]);
      copies.back().instruction = join(sentences[i]);
    }
    std::vector<const data::Episode*> ptrs;
    for (const auto& c : copies) ptrs.push_back(&c);
    return agent.score(ptrs);
  };
  auto s_greedy = scored(greedy), s_beam = scored(beam4);
  for (std::size_t i = 0; i < episodes.size(); ++i) {
    EXPECT_GE(s_beam[i], s_greedy[i] - 1e-4) << i;
    EXPECT_LE(s_beam[i], 0.0);
  }
  EXPECT_THROW(agent.describe(episodes, {"beam", 0}), DataError);
  EXPECT_THROW(agent.describe(episodes, {"pragmatic", 4}), DataError);
}

TEST_F(SpeakerTinyWorld, ScoreIsTheTeacherForcedLogProbabilityAndPrefersTheRightRoute) {
  agents::Workspace ws(recipe());
  agents::SpeakerAgent agent(ws, torch::kCPU);
  train(agent, ws, 60);
  // Per episode: its own instruction vs another episode's instruction on the same route.
  auto episodes = batch(ws, 8);
  auto own = agent.score(episodes);
  std::vector<data::Episode> swapped;
  for (std::size_t i = 0; i < episodes.size(); ++i) {
    swapped.push_back(*episodes[i]);
    swapped.back().instruction = episodes[(i + 4) % episodes.size()]->instruction;
  }
  std::vector<const data::Episode*> ptrs;
  for (const auto& s : swapped) ptrs.push_back(&s);
  auto other = agent.score(ptrs);
  double own_sum = 0, other_sum = 0;
  for (std::size_t i = 0; i < own.size(); ++i) {
    EXPECT_LT(own[i], 0.0);
    own_sum += own[i];
    other_sum += other[i];
  }
  EXPECT_GT(own_sum, other_sum);  // trained instructions are likelier on their own routes
  // Chunking by batch size does not change a score.
  auto again = agent.score({episodes[3]});
  EXPECT_NEAR(again[0], own[3], 1e-4);
}

TEST_F(SpeakerTinyWorld, CausalModuleOnTheRouteEncoderAddsATermThatReachesTheEncoder) {
  agents::Workspace ws(recipe({"causal.enabled=true", "causal.attach=attended_view"}));
  agents::SpeakerAgent agent(ws, torch::kCPU);
  auto losses = agent.train_step(batch(ws, 8), true);
  ASSERT_EQ(losses.terms.size(), 2u);
  EXPECT_EQ(losses.terms[1].first, "causal");
  EXPECT_GT(losses.terms[1].second.item<double>(), 0.0);
  EXPECT_TRUE(losses.stats.contains("causal_r2"));
  EXPECT_TRUE(losses.stats.contains("causal_grad_ratio"));
  EXPECT_GT(losses.stats["causal_grad_ratio"].get<double>(), 0.0);
}

// A GloVe-format file for the tiny world's vocabulary: word i gets the vector (i, i/2, -i, 1);
// one word is left out so that its row stays as initialised.
std::string write_word_vectors(const data::WordTokenizer& words, const std::string& left_out) {
  const auto path = fs::temp_directory_path() / ("vln_glove_" + std::to_string(::getpid()));
  std::ofstream out(path);
  for (int id = 3; id < words.vocab_size() - 1; ++id) {
    const auto& w = words.vocab()[static_cast<std::size_t>(id)];
    if (w != left_out) out << w << " " << id << " " << id / 2.0 << " " << -id << " 1\n";
  }
  return path.string();
}

TEST_F(SpeakerTinyWorld, FrozenWordVectorsAreLoadedIntoBothAgentsAndStayFixed) {
  agents::Workspace plain(recipe());
  const auto& words = dynamic_cast<const data::WordTokenizer&>(*plain.tokenizer);
  const std::string left_out = words.vocab()[5];
  const auto file = write_word_vectors(words, left_out);
  for (const std::string kind : {"speaker", "follower"}) {
    agents::Workspace ws(recipe(
        {"agent.kind=" + kind, "model.word_vectors=\"" + file + "\"", "model.word_embedding=4"}));
    auto agent = agents::make_agent(ws, torch::kCPU);
    const std::string name =
        kind == "speaker" ? "decoder.embedding.weight" : "encoder.embedding.weight";
    auto weight = agent->modules()[0].module->named_parameters()[name];
    EXPECT_FALSE(weight.requires_grad()) << kind;
    EXPECT_FLOAT_EQ(weight[7][0].item<float>(), 7.0f) << kind;
    EXPECT_FLOAT_EQ(weight[7][1].item<float>(), 3.5f) << kind;
    EXPECT_FLOAT_EQ(weight[7][2].item<float>(), -7.0f) << kind;
    EXPECT_NE(weight[5][0].item<float>(), 5.0f)
        << kind << ": " << left_out << " is not in the file";
    auto before = weight.clone();
    auto losses = agent->train_step(batch(ws, 4), false);
    for (auto& o : agent->optimizers()) o.optimizer->zero_grad();
    losses.total.backward();
    for (auto& o : agent->optimizers()) o.optimizer->step();
    EXPECT_TRUE(torch::equal(before, weight)) << kind << ": frozen vectors moved";
  }
  try {  // a dimension that differs from model.word_embedding is named
    agents::Workspace ws(recipe({"model.word_vectors=\"" + file + "\"", "model.word_embedding=8"}));
    agents::make_agent(ws, torch::kCPU);
    ADD_FAILURE() << "accepted 4-d vectors for an 8-d embedding";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("model.word_embedding"), std::string::npos) << e.what();
  }
  fs::remove(file);
}

}  // namespace
