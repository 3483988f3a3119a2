#include "vln/agents/workspace.hpp"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <set>
#include <sstream>

#include "vln/core/error.hpp"
#include "vln/core/hash.hpp"
#include "vln/core/io.hpp"
#include "vln/core/rng.hpp"
#include "vln/data/dataset.hpp"

namespace vln::agents {
namespace {

std::string hex64(std::uint64_t v) {
  std::ostringstream out;
  out << std::hex << std::setw(16) << std::setfill('0') << v;
  return out.str();
}

}  // namespace

Workspace::Workspace(const Recipe& r, const std::string& tokenizer_file) : recipe(r) {
  data::Dataset dataset(recipe.data_dir, recipe.connectivity);
  data_dir = dataset.dir();
  connectivity_dir = dataset.connectivity_dir();
  graphs = std::make_shared<const graph::NavGraphSet>(connectivity_dir);
  nav_cache = std::make_shared<sim::NavigableCache>(*graphs, sim::SimConfig{});
  if (!recipe.features.empty()) {
    feature_file = recipe.features.size() > 4 &&
                           recipe.features.compare(recipe.features.size() - 4, 4, ".tsv") == 0
                       ? recipe.features
                       : dataset.feature_file(recipe.features);
    features = std::make_unique<data::FeatureStore>(data::FeatureStore::read_tsv(feature_file));
  }
  std::string train_path = dataset.split_path(recipe.train_split);
  train_episodes = dataset.load_episodes(recipe.train_split);
  if (recipe.max_train_episodes > 0 &&
      train_episodes.size() > static_cast<std::size_t>(recipe.max_train_episodes))
    train_episodes.resize(static_cast<std::size_t>(recipe.max_train_episodes));
  if (train_episodes.empty())
    throw DataError(train_path, "", recipe.train_split, "the training split has no episodes");
  dataset_fingerprint = hex64(stable_hash(io::read_file(train_path))) + "/" +
                        std::to_string(recipe.max_train_episodes) + "/" +
                        (recipe.features.empty() ? "no-vision" : recipe.features) + "/" +
                        std::to_string(feature_dim());

  const auto convention = recipe.tokenizer_convention;
  if (!tokenizer_file.empty() || !recipe.vocabulary.empty()) {
    tokenizer = data::load_tokenizer(recipe::to_string(recipe.tokenizer_kind),
                                     tokenizer_file.empty() ? recipe.vocabulary : tokenizer_file,
                                     convention);
    return;
  }
  std::vector<std::string> sentences;
  for (const auto& ep : train_episodes) sentences.push_back(ep.instruction);
  if (recipe.tokenizer_kind == recipe::TokenizerKind::kWord) {
    tokenizer = std::make_unique<data::WordTokenizer>(
        data::WordTokenizer::build(sentences, recipe.min_count, convention));
  } else {
    // Trained afresh (deterministic: single-threaded, unshuffled) and kept only in the run dir:
    // the dataset stays read-only and byte-identical.
    tokenizer = std::make_unique<data::SentencePieceTokenizer>(
        data::SentencePieceTokenizer::train(sentences, recipe.vocab_size));
  }
}

nlohmann::json Workspace::data_signature() const {
  std::ostringstream fingerprint;
  fingerprint << std::hex << tokenizer->fingerprint();
  nlohmann::json out = {{"vocab_size", tokenizer->vocab_size()},
                        {"tokenizer_kind", tokenizer->kind()},
                        {"tokenizer_fingerprint", fingerprint.str()},
                        {"feature_dim", feature_dim()},
                        {"dataset_fingerprint", dataset_fingerprint}};
  // Only a reference convention is named: vln's own runs keep the signatures they had.
  if (recipe.tokenizer_convention != data::VocabularyConvention::kVln)
    out["tokenizer_convention"] = data::to_string(recipe.tokenizer_convention);
  return out;
}

std::pair<std::vector<float>, std::vector<float>> Workspace::train_feature_statistics() const {
  VLN_CHECK(features, "train_feature_statistics without features");
  std::set<std::string> scans;
  for (const auto& ep : train_episodes) scans.insert(ep.scan);
  const auto dim = static_cast<std::size_t>(features->dim());
  std::vector<double> sum(dim, 0.0), sum_sq(dim, 0.0);
  std::size_t count = 0;
  for (std::size_t row = 0; row < features->size(); ++row) {
    if (!scans.count(features->scan(row))) continue;
    const float* views = features->row(row);
    for (int v = 0; v < data::FeatureStore::kViews; ++v, ++count)
      for (std::size_t d = 0; d < dim; ++d) {
        const double x = views[static_cast<std::size_t>(v) * dim + d];
        sum[d] += x;
        sum_sq[d] += x * x;
      }
  }
  if (count == 0)
    throw DataError(feature_file, "", "features",
                    "no feature rows for the scans of the train split");
  std::vector<float> mean(dim), std(dim);
  for (std::size_t d = 0; d < dim; ++d) {
    const double m = sum[d] / static_cast<double>(count);
    mean[d] = static_cast<float>(m);
    std[d] = static_cast<float>(std::sqrt(std::max(0.0, sum_sq[d] / count - m * m)));
  }
  return {mean, std};
}

std::string tokenizer_file_name(recipe::TokenizerKind tokenizer_kind) {
  return tokenizer_kind == recipe::TokenizerKind::kWord ? "tokenizer.txt" : "tokenizer.model";
}

std::string Workspace::split_path(const std::string& split) const {
  return data::Dataset(data_dir, connectivity_dir).split_path(split);
}

std::vector<data::Episode> Workspace::split_episodes(const std::string& split) const {
  auto episodes = data::Dataset(data_dir, connectivity_dir).load_episodes(split);
  if (recipe.max_val_episodes > 0 &&
      episodes.size() > static_cast<std::size_t>(recipe.max_val_episodes))
    episodes.resize(static_cast<std::size_t>(recipe.max_val_episodes));
  return episodes;
}

}  // namespace vln::agents
