#include "vln/agents/agent.hpp"

#include "vln/agents/envdrop/envdrop_agent.hpp"
#include "vln/agents/envdrop/envdrop_speaker_agent.hpp"
#include "vln/agents/seq2seq/seq2seq_agent.hpp"
#include "vln/agents/speaker_follower/follower_agent.hpp"
#include "vln/agents/speaker_follower/speaker_agent.hpp"
#include "vln/core/error.hpp"
#include "vln/core/log.hpp"
#include "vln/data/word_vectors.hpp"

namespace vln::agents {

std::vector<torch::Tensor> Agent::parameters() {
  std::vector<torch::Tensor> out;
  for (const auto& m : modules())
    for (const auto& p : m.module->parameters()) out.push_back(p);
  return out;
}

void Agent::set_training(bool on) {
  for (const auto& m : modules()) m.module->train(on);
}

std::vector<std::vector<std::string>> Agent::describe(const std::vector<const data::Episode*>&,
                                                      const DecodeOptions&) {
  throw DataError("agent", kind(), "agent.kind",
                  "this agent follows instructions; only a speaker writes them");
}

std::unique_ptr<Agent> make_agent(const Workspace& workspace, torch::Device device) {
  const auto& kind = workspace.recipe.agent_kind;
  if (kind == "seq2seq") return std::make_unique<Seq2SeqAgent>(workspace, device);
  if (kind == "follower") return std::make_unique<FollowerAgent>(workspace, device);
  if (kind == "speaker") return std::make_unique<SpeakerAgent>(workspace, device);
  if (kind == "envdrop") return std::make_unique<EnvDropAgent>(workspace, device);
  if (kind == "envdrop_speaker") return std::make_unique<EnvDropSpeakerAgent>(workspace, device);
  throw recipe_error(workspace.recipe, "agent.kind",
                     "unknown agent \"" + kind +
                         "\" (expected seq2seq, follower, speaker, envdrop or envdrop_speaker)");
}

std::optional<std::pair<torch::Tensor, torch::Tensor>> recipe_word_vectors(const Workspace& ws) {
  const Recipe& recipe = ws.recipe;
  if (recipe.word_vectors.empty()) return std::nullopt;
  const auto* words = dynamic_cast<const data::WordTokenizer*>(ws.tokenizer.get());
  if (!words)
    throw recipe_error(recipe, "model.word_vectors", "word vectors need tokenizer.kind \"word\"");
  auto read = data::read_word_vectors(recipe.word_vectors, *words);
  if (read.dim != recipe.word_embedding)
    throw recipe_error(recipe, "model.word_embedding",
                       "expected the dimension of " + recipe.word_vectors + " (" +
                           std::to_string(read.dim) + "), got " +
                           std::to_string(recipe.word_embedding));
  VLN_INFO("word vectors " << recipe.word_vectors << ": " << read.found_count << " of "
                           << words->vocab_size() << " tokens found ("
                           << (recipe.freeze_word_vectors ? "frozen" : "trained") << ")");
  const auto vocab = static_cast<std::int64_t>(read.found.size());
  auto vectors = torch::from_blob(read.values.data(), {vocab, read.dim}, torch::kFloat).clone();
  auto found = torch::zeros({vocab}, torch::kBool);
  for (std::int64_t i = 0; i < vocab; ++i) found[i] = static_cast<bool>(read.found[static_cast<std::size_t>(i)]);
  return std::make_pair(vectors, found);
}

std::unique_ptr<torch::optim::Optimizer> make_optimizer(const Recipe& recipe,
                                                        std::vector<torch::Tensor> parameters) {
  const auto& name = recipe.optimizer;
  if (name == "adam")
    return std::make_unique<torch::optim::Adam>(
        std::move(parameters),
        torch::optim::AdamOptions(recipe.lr).weight_decay(recipe.weight_decay));
  if (name == "rmsprop")
    return std::make_unique<torch::optim::RMSprop>(std::move(parameters),
                                                   torch::optim::RMSpropOptions(recipe.lr)
                                                       .weight_decay(recipe.weight_decay)
                                                       .momentum(recipe.momentum));
  if (name == "sgd")
    return std::make_unique<torch::optim::SGD>(std::move(parameters),
                                               torch::optim::SGDOptions(recipe.lr)
                                                   .weight_decay(recipe.weight_decay)
                                                   .momentum(recipe.momentum));
  throw recipe_error(recipe, "train.optimizer",
                     "unknown optimiser \"" + name + "\" (expected adam, rmsprop or sgd)");
}

}  // namespace vln::agents
