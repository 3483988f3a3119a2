#include "vln/agents/agent.hpp"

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
  for (std::int64_t i = 0; i < vocab; ++i)
    found[i] = static_cast<bool>(read.found[static_cast<std::size_t>(i)]);
  return std::make_pair(vectors, found);
}

std::unique_ptr<torch::optim::Optimizer> make_optimizer(const Recipe& recipe,
                                                        std::vector<torch::Tensor> parameters) {
  switch (recipe.optimizer) {
    case recipe::Optimizer::kAdam:
      return std::make_unique<torch::optim::Adam>(
          std::move(parameters),
          torch::optim::AdamOptions(recipe.lr).weight_decay(recipe.weight_decay));
    case recipe::Optimizer::kRmsprop:
      return std::make_unique<torch::optim::RMSprop>(std::move(parameters),
                                                     torch::optim::RMSpropOptions(recipe.lr)
                                                         .weight_decay(recipe.weight_decay)
                                                         .momentum(recipe.momentum));
    case recipe::Optimizer::kSgd:
      return std::make_unique<torch::optim::SGD>(std::move(parameters),
                                                 torch::optim::SGDOptions(recipe.lr)
                                                     .weight_decay(recipe.weight_decay)
                                                     .momentum(recipe.momentum));
  }
  VLN_CHECK(false, "optimizer " << recipe::to_string(recipe.optimizer));
}

}  // namespace vln::agents
