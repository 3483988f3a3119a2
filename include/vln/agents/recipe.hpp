// Training recipes: JSON files in recipes/ (schema documented in docs/recipes.md, generated from
// the table in recipe.cpp, `vln_train --schema`). A recipe is a JSON object of sections
// ("agent", "data", "tokenizer", "decode", "model", "causal", "train", "back_translation",
// "ablation") whose keys all have
// defaults; a file only states what differs. Unknown keys and wrong types are errors naming the key
// and the file. Every key can be overridden from the command line: "train.iters=200" (the value is
// parsed as JSON when it parses, else taken as a string).
//
// This header is torch-free: the CLI and eval tools can read recipes without LibTorch.
#pragma once

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "vln/core/error.hpp"

namespace vln::agents {

struct Recipe {
  std::string name;        ///< run name (informative)
  std::string agent_kind;  ///< "seq2seq" | "follower" | "speaker" | "envdrop" (make_agent)
  // ---- data
  std::string data_dir;      ///< dataset directory (relative paths: to the current dir)
  std::string connectivity;  ///< connectivity dir; "" = resolved by vln::data::Dataset
  std::string features;      ///< feature name (<data>/features/<name>.tsv) or a .tsv path;
                             ///< "" = no-vision mode (the decoder sees actions only)
  std::string train_split;   ///< default "train"
  std::vector<std::string> val_splits;  ///< default ["val_seen", "val_unseen"]
  int max_train_episodes = 0;           ///< 0 = all; else the first N episodes (file order)
  int max_val_episodes = 0;             ///< 0 = all; else the first N episodes of each val split
  std::string augmentation;             ///< R2R file of augmented episodes; "" = none
  // ---- tokenizer
  std::string tokenizer_kind;        ///< "word" (R2R vocabulary) | "sentencepiece"
  int vocab_size = 0;                ///< sentencepiece vocabulary size (specials included)
  int min_count = 5;                 ///< word tokenizer: minimum train count
  int max_instruction_length = 80;   ///< tokens, EOS included (reference 80)
  std::string vocabulary;            ///< word vocabulary file; "" = built from the train split
  std::string tokenizer_convention;  ///< "vln" | "mattersim" | "speaker_follower" | "envdrop"
  // ---- decoding
  std::string speaker_rule;  ///< "reference" (as the speaker's code base decodes) | "strict"
  // ---- model
  int word_embedding = 256, action_embedding = 32, hidden = 512;
  std::string word_vectors;         ///< GloVe-format text file; "" = learned word embeddings
  bool freeze_word_vectors = true;  ///< with word_vectors: fixed, no embedding dropout
  double dropout = 0.5;
  int visual_projection = 0;     ///< 0 = off; else g_t = LayerNorm(ReLU(W f_t)) of this size
  double feature_dropout = 0.3;  ///< EnvDrop: dropout on the visual part of view/candidate rows
  std::string subout;            ///< EnvDrop encoder init: "max" | "tanh"
  // ---- causal understanding module
  bool causal = false;
  double causal_alpha = 1.0;
  std::string causal_attach;  ///< "input_feature" | "visual_projection" | "attended_context" |
                              ///< "attended_view" | "candidate" (per agent kind)
  std::string causal_target;  ///< "detached" | "live"
  int causal_diagnostic_interval = 50;  ///< iterations between gradient-ratio measurements
  // ---- optimisation
  std::string feedback;    ///< "teacher" | "sample" (student forcing) | "argmax"
  std::string optimizer;   ///< "adam" | "rmsprop" | "sgd"
  double ml_weight = 0.2;  ///< EnvDrop `sample`: weight of the teacher-forced IL loss
  double grad_clip = 0;    ///< gradient-norm clip per agent clip group; 0 = off
  double momentum = 0;     ///< rmsprop / sgd
  double lr = 1e-4;
  std::string lr_schedule;  ///< "constant" | "linear" (linear decay to 0 at the last iter)
  double weight_decay = 5e-4;
  int batch_size = 100;
  int iters = 5000;
  int pretrain_iters = 0;    ///< first iterations on train + augmentation (then train only)
  int val_interval = 100;    ///< iterations between validations (and `last` checkpoints)
  int max_episode_len = 20;  ///< decoder steps per episode
  std::uint64_t seed = 1;
  int threads = 1;     ///< torch intra-op threads (OpenBLAS is pinned to 1)
  std::string device;  ///< "cpu" | "cuda" | "cuda:N"
  // ---- ablations
  bool zero_vision = false;        ///< feed all-zero view features
  bool empty_instruction = false;  ///< feed only <EOS> as the instruction

  nlohmann::json resolved;  ///< the full resolved recipe (every key), as saved in run dirs
  std::string source;       ///< the recipe file (for error messages)
  /// key -> the --set assignment that gave its value, so errors blame the command line.
  std::map<std::string, std::string> set_by;
};

/// The error for a bad value of `key`: blamed on "--set key=value" when the value came from
/// the command line, else on the recipe file.
DataError recipe_error(const Recipe& recipe, const std::string& key, const std::string& problem);

/// Upper bounds of train.max_episode_len (each step's activations are kept for the backward
/// pass) and train.threads (LibTorch's pool; beyond the cores only contention).
constexpr int kMaxEpisodeLen = 1000;
constexpr int kMaxThreads = 256;

/// Defaults for every key, as a nested JSON object.
nlohmann::json default_recipe();

/// Apply "section.key=value" to `doc` (a nested recipe object). Unknown key / type mismatch ->
/// vln::DataError("--set", assignment, key, ...).
void apply_override(nlohmann::json& doc, const std::string& assignment);

/// Validate a user recipe object against the schema and fill defaults; then apply the
/// overrides. `source` names the file in errors; a value given by an override is blamed on
/// that override. Numbers a field cannot hold (an integer past its C++ type, a float beyond
/// FLT_MAX, a --set number a double cannot hold) are errors, never wrapped or rounded.
Recipe parse_recipe(const nlohmann::json& user, const std::string& source,
                    const std::vector<std::string>& overrides = {});
/// Read a recipe file (JSON syntax errors name line and column) and parse it.
Recipe load_recipe(const std::string& path, const std::vector<std::string>& overrides = {});

/// The schema as a Markdown table (key, type, default, meaning) for docs/recipes.md.
std::string recipe_schema_markdown();

}  // namespace vln::agents
