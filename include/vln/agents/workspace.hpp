// Everything an agent is built on from disk: the recipe, the dataset's graphs, features,
// tokenizer and training episodes.
#pragma once

#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "vln/data/episode.hpp"
#include "vln/data/features.hpp"
#include "vln/data/tokenizer.hpp"
#include "vln/graph/nav_graph.hpp"
#include "vln/recipe/recipe.hpp"
#include "vln/sim/simulator.hpp"

namespace vln::agents {

// Every agent reads its recipe.
using recipe::Recipe;
using recipe::recipe_error;

struct Workspace {
  /// Loads the dataset named by the recipe. The tokenizer: `tokenizer_file` if non-empty
  /// (a run's saved tokenizer), else recipe.vocabulary if set, else built (word) or trained
  /// (sentencepiece) from the train split; a word vocabulary's start token placed by
  /// recipe.tokenizer_convention. Nothing is written: the trainer keeps the tokenizer in the run
  /// dir, and the dataset stays read-only.
  Workspace(const Recipe& recipe, const std::string& tokenizer_file = "");

  Recipe recipe;
  std::string data_dir, connectivity_dir, feature_file;  ///< feature_file "" = no-vision
  std::shared_ptr<const graph::NavGraphSet> graphs;      ///< shared so a decode can hand it on
  std::shared_ptr<const sim::NavigableCache> nav_cache;
  std::unique_ptr<data::FeatureStore> features;  ///< null in no-vision mode
  std::unique_ptr<data::Tokenizer> tokenizer;
  std::vector<data::Episode> train_episodes;
  std::string dataset_fingerprint;  ///< hash of the train split file + feature name/dim

  int feature_dim() const { return features ? features->dim() : 0; }
  /// The tokenizer's and dataset's part of a checkpoint signature: vocab_size,
  /// tokenizer_kind, tokenizer_fingerprint, feature_dim, dataset_fingerprint.
  nlohmann::json data_signature() const;
  /// Per-dimension mean and standard deviation (population) of the view features over every
  /// view of every viewpoint of the train split's scans; what a fixed causal target is
  /// standardised with. Requires features.
  std::pair<std::vector<float>, std::vector<float>> train_feature_statistics() const;
  /// Episodes of a split, capped by recipe.max_val_episodes.
  std::vector<data::Episode> split_episodes(const std::string& split) const;
  /// Path of the split file (for error messages and the evaluator).
  std::string split_path(const std::string& split) const;
};

/// The file name of the tokenizer kept in a run directory for `tokenizer_kind`.
std::string tokenizer_file_name(recipe::TokenizerKind tokenizer_kind);

}  // namespace vln::agents
