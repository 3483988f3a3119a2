// Training recipes: JSON files in recipes/ (schema documented in docs/recipes.md, generated from
// the table in recipe.cpp, `vln_train --schema`). A recipe is a JSON object of sections
// ("agent", "data", "tokenizer", "decode", "model", "causal", "train", "back_translation",
// "ablation") whose keys all have
// defaults; a file only states what differs. Unknown keys and wrong types are errors naming the key
// and the file. Every key can be overridden from the command line: "train.iters=200" (the value is
// parsed as JSON when it parses, else taken as a string).
//
// This module is torch-free: the CLI and eval tools (and the recipe fuzzer) read recipes without
// LibTorch. Which agent kinds exist and which causal.attach values each accepts is the agents'
// registration table's to say (agents::check_recipe).
#pragma once

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "vln/core/error.hpp"
#include "vln/data/tokenizer.hpp"

namespace vln::recipe {

// The recipe's string-valued keys, parsed once (the JSON and every record keep the strings,
// to_string below gives them back).
enum class TokenizerKind { kWord, kSentencePiece };
enum class SpeakerRule { kReference, kStrict };
enum class Subout { kMax, kTanh };
/// Where the Causal Understanding Module sits (the agents accept a subset each).
enum class CausalAttachment {
  kInputFeature,
  kVisualProjection,
  kAttendedContext,
  kAttendedView,
  kCandidate
};
enum class CausalTarget { kDetached, kLive };
enum class Feedback { kTeacher, kSample, kArgmax };
enum class Optimizer { kAdam, kRmsprop, kSgd };
enum class LrSchedule { kConstant, kLinear };
/// Where one environmental-dropout mask is shared in back-translation.
enum class MaskScope { kBatch, kScan, kViewpoint };

std::string to_string(TokenizerKind v);
std::string to_string(data::VocabularyConvention v);
std::string to_string(SpeakerRule v);
std::string to_string(Subout v);
std::string to_string(CausalAttachment v);
std::string to_string(CausalTarget v);
std::string to_string(Feedback v);
std::string to_string(Optimizer v);
std::string to_string(LrSchedule v);
std::string to_string(MaskScope v);

/// EnvDrop's back-translation with environmental dropout (section back_translation).
struct BackTranslationKeys {
  std::string speaker_run;   ///< an envdrop_speaker run; "" = off
  std::string listener_run;  ///< a run whose networks start the listener; "" = from scratch
  MaskScope mask_scope = MaskScope::kBatch;
  double real_ml_weight = 0.2, augmented_ml_weight = 0.6;
  bool enabled() const { return !speaker_run.empty(); }
};

struct Recipe {
  std::string name;        ///< run name (informative)
  std::string agent_kind;  ///< a registered agent (agents::agent_kinds())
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
  TokenizerKind tokenizer_kind = TokenizerKind::kWord;
  int vocab_size = 0;               ///< sentencepiece vocabulary size (specials included)
  int min_count = 5;                ///< word tokenizer: minimum train count
  int max_instruction_length = 80;  ///< tokens, EOS included (reference 80)
  std::string vocabulary;           ///< word vocabulary file; "" = built from the train split
  data::VocabularyConvention tokenizer_convention = data::VocabularyConvention::kVln;
  // ---- decoding
  SpeakerRule speaker_rule = SpeakerRule::kReference;
  // ---- model
  int word_embedding = 256, action_embedding = 32, hidden = 512;
  std::string word_vectors;         ///< GloVe-format text file; "" = learned word embeddings
  bool freeze_word_vectors = true;  ///< with word_vectors: fixed, no embedding dropout
  double dropout = 0.5;
  int visual_projection = 0;     ///< 0 = off; else g_t = LayerNorm(ReLU(W f_t)) of this size
  double feature_dropout = 0.3;  ///< EnvDrop: dropout on the visual part of view/candidate rows
  Subout subout = Subout::kMax;  ///< EnvDrop encoder init
  // ---- causal understanding module
  bool causal = false;
  double causal_alpha = 1.0;
  CausalAttachment causal_attach = CausalAttachment::kInputFeature;
  CausalTarget causal_target = CausalTarget::kDetached;
  int causal_diagnostic_interval = 50;  ///< iterations between gradient-ratio measurements
  // ---- optimisation
  Feedback feedback = Feedback::kTeacher;
  Optimizer optimizer = Optimizer::kAdam;
  double ml_weight = 0.2;  ///< EnvDrop `sample`: weight of the teacher-forced IL loss
  double grad_clip = 0;    ///< gradient-norm clip per agent clip group; 0 = off
  double momentum = 0;     ///< rmsprop / sgd
  double lr = 1e-4;
  LrSchedule lr_schedule = LrSchedule::kConstant;
  double weight_decay = 5e-4;
  int batch_size = 100;
  int iters = 5000;
  int pretrain_iters = 0;    ///< first iterations on train + augmentation (then train only)
  int val_interval = 100;    ///< iterations between validations (and `last` checkpoints)
  int max_episode_len = 20;  ///< decoder steps per episode
  std::uint64_t seed = 1;
  int threads = 1;     ///< torch intra-op threads (OpenBLAS is pinned to 1)
  std::string device;  ///< "cpu" | "cuda" | "cuda:N"
  BackTranslationKeys back_translation;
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

}  // namespace vln::recipe
