#include "vln/recipe/recipe.hpp"

#include <algorithm>
#include <cerrno>
#include <cfloat>
#include <climits>
#include <cmath>
#include <cstdlib>
#include <map>
#include <sstream>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"

namespace vln::recipe {
namespace {

using nlohmann::json;

enum class Type { Int, Float, Bool, String, StringList };

struct Field {
  const char* key;  // "section.name"
  Type type;
  json default_value;
  std::vector<std::string> allowed;  // for strings: allowed values (empty = any)
  const char* doc;
};

const std::vector<Field>& schema() {
  static const std::vector<Field> fields = {
      {"name", Type::String, "", {}, "Run name (informative; the run dir is --out)."},
      {"agent.kind",
       Type::String,
       "seq2seq",
       {},
       "The agent trained and decoded, one of the registered agents (the table of "
       "`vln::agents::agent_kinds()`, listed below with the `causal.attach` values each "
       "accepts): `seq2seq` (Anderson et al. 2018, low-level actions), `follower` "
       "(Speaker-Follower's follower, Fried et al. 2018, panoramic actions), `speaker` "
       "(Speaker-Follower's speaker: writes an instruction for a route; validated and selected by "
       "BLEU), `envdrop` (EnvDrop's listener, Tan et al. 2019, panoramic actions, IL or IL + A2C) "
       "or `envdrop_speaker` (EnvDrop's speaker: candidate-feature route encoder with two "
       "bidirectional LSTMs and view attention; validated and selected by BLEU)."},
      {"data.dir",
       Type::String,
       "data/synthetic_r2r",
       {},
       "Dataset directory (synthetic world or R2R). `vln_train --data` overrides it."},
      {"data.connectivity",
       Type::String,
       "",
       {},
       "Connectivity directory; empty = `<dir>/connectivity`, else `<dir>/../connectivity`."},
      {"data.features",
       Type::String,
       "",
       {},
       "Feature name (`<dir>/features/<name>.tsv`) or a path to a .tsv; empty = no-vision mode "
       "(the decoder sees only the previous action)."},
      {"data.train_split", Type::String, "train", {}, "Split trained on."},
      {"data.val_splits",
       Type::StringList,
       json::array({"val_seen", "val_unseen"}),
       {},
       "Splits evaluated greedily every `train.val_interval` iterations; the selected checkpoint "
       "is chosen on `val_unseen` (else the last split listed): higher SR by more than one "
       "standard error, else within it lower NE."},
      {"data.max_train_episodes", Type::Int, 0, {}, "0 = all; else the first N train episodes."},
      {"data.augmentation",
       Type::String,
       "",
       {},
       "Augmented training episodes (an R2R-format file, e.g. written by `vln_augment` from a "
       "speaker run); \"\" = none. Drawn from only during `train.pretrain_iters`."},
      {"data.max_val_episodes",
       Type::Int,
       0,
       {},
       "0 = all (the default: selection on the full split); else the first N episodes of "
       "each validation split, a speed choice that makes selection noisier."},
      {"tokenizer.kind",
       Type::String,
       "word",
       {"word", "sentencepiece"},
       "`word`: the R2R vocabulary (train words with count >= min_count); `sentencepiece`: a "
       "unigram model trained on the train instructions, kept in the run dir (the dataset is "
       "never written)."},
      {"tokenizer.vocab_size",
       Type::Int,
       1000,
       {},
       "sentencepiece vocabulary size, specials included (ignored by `word`)."},
      {"tokenizer.min_count", Type::Int, 5, {}, "word tokenizer: minimum train count (R2R: 5)."},
      {"tokenizer.max_length",
       Type::Int,
       80,
       {},
       "Instruction length cap in tokens, EOS included (reference 80)."},
      {"tokenizer.vocabulary",
       Type::String,
       "",
       {},
       "A word vocabulary file (one token per line, as R2R's `train_vocab.txt`) whose line "
       "numbers are the token ids; \"\" = built from the train split (`tokenizer.min_count`). "
       "`vln_import --vocab` sets it to the vocabulary the reference trained with."},
      {"tokenizer.convention",
       Type::String,
       "vln",
       {"vln", "mattersim", "speaker_follower", "envdrop"},
       "Where the word vocabulary's start token is (reference digest 2.4, 9): `vln` appends "
       "`<BOS>` after the words; `mattersim` has none (Seq2Seq only); `speaker_follower` feeds "
       "id 3 (in MatterSim's file the word \"the\"); `envdrop` appends `<BOS>` (the file must "
       "not hold it). `vln_import` sets it from `--from`."},
      {"decode.speaker_rule",
       Type::String,
       "reference",
       {"reference", "strict"},
       "How a speaker chooses words: `reference` as its code base does (EnvDrop: only `<UNK>` "
       "forbidden, and an instruction without `<EOS>` within 120 tokens comes out empty, as "
       "its `shrink` does; Speaker-Follower: nothing forbidden, the words kept); `strict`: "
       "`<UNK>`, `<PAD>` and a `<BOS>` start token never emitted, and an instruction without "
       "`<EOS>` keeps its words."},
      {"model.word_embedding", Type::Int, 256, {}, "Word embedding size (reference 256)."},
      {"model.word_vectors",
       Type::String,
       "",
       {},
       "Pre-trained word vectors in GloVe's text format (a word and its values per line) for "
       "the instruction encoder (and the speaker's decoder); `model.word_embedding` must equal "
       "their dimension and `tokenizer.kind` be `word`. \"\" = learned embeddings. "
       "Speaker-Follower: 300-d GloVe, frozen."},
      {"model.freeze_word_vectors",
       Type::Bool,
       true,
       {},
       "With `model.word_vectors`: keep them fixed and drop the embedding dropout, as "
       "Speaker-Follower does; false fine-tunes them."},
      {"model.action_embedding", Type::Int, 32, {}, "Action embedding size (reference 32)."},
      {"model.hidden", Type::Int, 512, {}, "LSTM hidden size (reference 512)."},
      {"model.dropout", Type::Float, 0.5, {}, "Dropout probability (reference 0.5)."},
      {"model.feature_dropout",
       Type::Float,
       0.3,
       {},
       "EnvDrop: dropout on the visual part (not the angle part) of the view and candidate "
       "features at every decoder step (reference 0.3; back-translation 0.4). Other agents "
       "ignore it."},
      {"model.subout",
       Type::String,
       "max",
       {"max", "tanh"},
       "EnvDrop encoder's decoder initialisation: `max` = tanh(Linear(max over time of the "
       "bidirectional context, padded zeros included)) (agent.bash), `tanh` = tanh(Linear([h_bwd "
       "; h_fwd])). Other agents ignore it."},
      {"model.visual_projection",
       Type::Int,
       0,
       {},
       "0: the decoder consumes the view feature f_t (reference); N > 0: it consumes a learned "
       "projection g_t = LayerNorm(ReLU(W f_t)) of size N (needed by `causal.attach` "
       "`visual_projection`; with the module off it is that attachment's architecture-only "
       "control). The follower: its visual attention reads LayerNorm(ReLU(W r)) of each "
       "panorama row r instead of r (the speaker has no projection). EnvDrop's listener: its "
       "view attention and candidate scoring read LayerNorm(ReLU(W row)) of every row (after "
       "feature dropout)."},
      {"causal.enabled",
       Type::Bool,
       false,
       {},
       "Attach the Causal Understanding Module (needs features)."},
      {"causal.alpha",
       Type::Float,
       1.0,
       {},
       "Weight of the causal term in the loss (paper: 1). The term is the standardised MSE "
       "summed over steps like the imitation loss, so 1 gives the two comparable weight."},
      {"causal.attach",
       Type::String,
       "input_feature",
       {"input_feature", "visual_projection", "attended_context", "attended_view", "candidate"},
       "Where the module sits (Seq2Seq). `input_feature`: predict f_{t+1} from [f_t ; E_a(a_t)] "
       "(a fixed input: the loss cannot reach the policy, kept as the control); "
       "`visual_projection`: predict g_{t+1} from [g_t ; E_a(a_t)] (needs "
       "`model.visual_projection`); `attended_context`: predict the next view feature from "
       "[h~_t ; E_a(a_t)], the decoder's attended context. The follower (`agent.kind follower`): "
       "`attended_view`, predict f~_{t+1} from [f~_t ; u_t], the attended panorama feature and "
       "the chosen candidate's embedding (Speaker-Follower's row of the reference digest 7); "
       "`candidate`, h_a = the chosen candidate's feature: in Speaker-Follower that row is u_t "
       "itself, so it is the same transition as `attended_view`; `visual_projection` (needs "
       "`model.visual_projection`), the same over the rows' learned projection, so f~_t is a "
       "learned representation. The speaker (`agent.kind speaker`) attaches it to its route "
       "encoder as `attended_view`. EnvDrop's listener (`agent.kind envdrop`): `attended_view` "
       "predicts f~_{t+1} from [f~_t ; a~_t] (the attended view feature and the angle embedding "
       "of the heading a_t left, fed at t+1), `candidate` from [f~_t ; g_{t,a_t}] (the chosen "
       "candidate's feature); with `model.visual_projection` > 0 (the decoder reads every view "
       "and candidate row as LayerNorm(ReLU(W row))) only `visual_projection`, the same "
       "transition over the attended projected row, a learned representation."},
      {"causal.target",
       Type::String,
       "detached",
       {"detached", "live"},
       "`detached`: no gradient flows through the target (it cannot be collapsed to fit the "
       "prediction); `live`: it does (only matters for learned targets)."},
      {"causal.diagnostic_interval",
       Type::Int,
       50,
       {},
       "Iterations between measurements of the causal/imitation gradient-norm ratio on the "
       "parameters both terms reach (each costs one extra backward pass per term)."},
      {"train.feedback",
       Type::String,
       "teacher",
       {"teacher", "sample", "argmax"},
       "`teacher` forcing, `sample` (student forcing) or `argmax` (the model's own greedy "
       "choice)."},
      {"train.ml_weight",
       Type::Float,
       0.2,
       {},
       "EnvDrop with `sample` feedback: weight of the teacher-forced rollout's imitation loss "
       "(cross-entropy summed over batch and steps / B) beside the sampled rollout's A2C loss "
       "(agent.bash 0.2; param.py default 0.05). `teacher` feedback weighs it 1. Other agents "
       "ignore it."},
      {"train.grad_clip",
       Type::Float,
       0.0,
       {},
       "Clip the gradient norm to this value before each optimiser step, per clip group of the "
       "agent (EnvDrop: the encoder and the decoder separately, reference 40; other agents: all "
       "parameters together); 0 = no clipping."},
      {"train.optimizer",
       Type::String,
       "adam",
       {"adam", "rmsprop", "sgd"},
       "Optimiser: `adam` (Seq2Seq, Speaker-Follower), `rmsprop` (EnvDrop), `sgd`; "
       "`train.weight_decay` applies to each, `train.momentum` to rmsprop and sgd."},
      {"train.momentum",
       Type::Float,
       0.0,
       {},
       "Momentum of `rmsprop` and `sgd` (ignored by adam)."},
      {"train.lr", Type::Float, 1e-4, {}, "Learning rate (reference 1e-4)."},
      {"train.lr_schedule",
       Type::String,
       "constant",
       {"constant", "linear"},
       "`linear` decays the learning rate linearly to 0 at the last iteration."},
      {"train.weight_decay", Type::Float, 5e-4, {}, "L2 weight decay (reference 5e-4)."},
      {"train.batch_size", Type::Int, 100, {}, "Episodes per iteration (reference 100)."},
      {"train.iters", Type::Int, 5000, {}, "Training iterations (reference: teacher 5000)."},
      {"train.pretrain_iters",
       Type::Int,
       0,
       {},
       "Speaker-Follower's schedule: the first N of `train.iters` iterations draw batches from "
       "one shuffled pool of the train split and `data.augmentation`; the rest fine-tune on the "
       "train split alone, the optimiser state carried over. 0 = no pre-training."},
      {"train.val_interval",
       Type::Int,
       100,
       {},
       "Iterations between validations and `last` checkpoints."},
      {"train.max_episode_len",
       Type::Int,
       20,
       {},
       "Decoder steps per episode (reference 20), 1 to 1000: a training rollout keeps every "
       "step's activations for the backward pass, so memory grows with it (1000 is 50x the "
       "reference)."},
      {"train.seed", Type::Int, 1, {}, "Seed for initialisation, shuffling, dropout, sampling."},
      {"train.threads",
       Type::Int,
       1,
       {},
       "LibTorch intra-op threads (OpenBLAS is pinned to 1 to avoid oversubscription), 1 to "
       "256: each is an OS thread in LibTorch's pool, and more than the cores only adds "
       "contention (a warning says so at start)."},
      {"train.device", Type::String, "cpu", {}, "`cpu`, `cuda` or `cuda:N`."},
      {"back_translation.speaker_run",
       Type::String,
       "",
       {},
       "EnvDrop's back-translation with environmental dropout (agent.kind `envdrop`; digest "
       "6.5): an `envdrop_speaker` run whose best checkpoint writes an instruction for each "
       "augmentation path (`data.augmentation`, e.g. the world's `R2R_aug_paths.json`; its "
       "instructions are ignored) under the rollout's environmental-dropout mask. Each iteration "
       "adds to the real batch's rollouts the same rollouts on as many random augmentation "
       "paths; one optimiser step. \"\" = off."},
      {"back_translation.listener_run",
       Type::String,
       "",
       {},
       "With back-translation: an `envdrop` run whose best checkpoint's networks initialise the "
       "listener (EnvDrop's bt_envdrop.bash --load; the optimisers start fresh). Iterations "
       "count from this run's start: `train.iters` back-translation iterations, not EnvDrop's "
       "absolute 200k. \"\" = from scratch."},
      {"back_translation.mask_scope",
       Type::String,
       "batch",
       {"batch", "scan", "viewpoint"},
       "Where one environmental-dropout mask (p = `model.feature_dropout`) is shared: `batch` "
       "= one mask per rollout for every view, candidate and step (the reference), `scan` = one "
       "per scan of the rollout, `viewpoint` = one per (scan, viewpoint)."},
      {"back_translation.real_ml_weight",
       Type::Float,
       0.2,
       {},
       "With back-translation and `sample` feedback: `train.ml_weight` of the real batch "
       "(EnvDrop hard-codes 0.2)."},
      {"back_translation.augmented_ml_weight",
       Type::Float,
       0.6,
       {},
       "With back-translation: the imitation weight of the back-translated batch (EnvDrop "
       "hard-codes 0.6; with `teacher` feedback the real batch keeps weight 1)."},
      {"ablation.zero_vision", Type::Bool, false, {}, "Feed all-zero view features."},
      {"ablation.empty_instruction",
       Type::Bool,
       false,
       {},
       "Replace every instruction by the empty one (only `<EOS>`)."},
  };
  return fields;
}

const char* type_label(Type t) {
  switch (t) {
    case Type::Int: return "integer";
    case Type::Float: return "number";
    case Type::Bool: return "boolean";
    case Type::String: return "string";
    case Type::StringList: return "list of strings";
  }
  return "?";
}

const Field* find_field(const std::string& key) {
  for (const auto& f : schema())
    if (key == f.key) return &f;
  return nullptr;
}

// A string-valued key's value as its enum: the index of the value in the schema's allowed list
// (check_value has refused any other value before).
template <class E>
E enum_at(const json& value, const char* key) {
  const auto& allowed = find_field(key)->allowed;
  const auto it = std::find(allowed.begin(), allowed.end(), value.get<std::string>());
  VLN_CHECK(it != allowed.end(), key << " = " << value.dump() << " passed validation");
  return static_cast<E>(it - allowed.begin());
}

std::string name_at(const char* key, int index) {
  return find_field(key)->allowed.at(static_cast<std::size_t>(index));
}

bool type_matches(Type t, const json& v) {
  switch (t) {
    case Type::Int: return v.is_number_integer();
    case Type::Float: return v.is_number();
    case Type::Bool: return v.is_boolean();
    case Type::String: return v.is_string();
    case Type::StringList:
      return v.is_array() &&
             std::all_of(v.begin(), v.end(), [](const json& e) { return e.is_string(); });
  }
  return false;
}

std::pair<std::string, std::string> split_key(const std::string& key) {
  auto dot = key.find('.');
  if (dot == std::string::npos) return {"", key};
  return {key.substr(0, dot), key.substr(dot + 1)};
}

json& slot(json& doc, const std::string& key) {
  auto [section, name] = split_key(key);
  return section.empty() ? doc[name] : doc[section][name];
}

const json& lookup(const json& doc, const std::string& key) {
  auto [section, name] = split_key(key);
  return section.empty() ? doc.at(name) : doc.at(section).at(name);
}

std::string known_keys_hint(const std::string& section) {
  std::string out;
  for (const auto& f : schema()) {
    auto [s, n] = split_key(f.key);
    if (s == section) out += (out.empty() ? "" : ", ") + std::string(f.key);
  }
  return out;
}

// The range of the C++ field an integer key is read into: train.seed is 64-bit, the rest int.
std::pair<std::int64_t, std::int64_t> integer_range(const std::string& key) {
  if (key == "train.seed") return {0, INT64_MAX};
  return {INT_MIN, INT_MAX};
}

// A number that its field cannot hold (an int past 2^31, a float past FLT_MAX, where the
// tensors would see inf) is refused rather than wrapped or rounded.
void check_range(const Field& field, const json& value, const std::string& source,
                 const std::string& record) {
  if (field.type == Type::Int) {
    auto [low, high] = integer_range(field.key);
    const bool fits = value.is_number_unsigned()
                          ? value.get<std::uint64_t>() <= static_cast<std::uint64_t>(high)
                          : value.get<std::int64_t>() >= low && value.get<std::int64_t>() <= high;
    if (!fits)
      throw DataError(source, record, field.key,
                      "integer " + value.dump() + " out of range (expected " + std::to_string(low) +
                          " to " + std::to_string(high) + ")");
  }
  if (field.type == Type::Float) {
    const double v = value.get<double>();
    if (!std::isfinite(v) || std::fabs(v) > FLT_MAX)
      throw DataError(
          source, record, field.key,
          "number " + value.dump() + " is beyond the float range (magnitude at most 3.4e38)");
  }
}

void check_value(const Field& field, const json& value, const std::string& source,
                 const std::string& record) {
  if (!type_matches(field.type, value))
    throw DataError(
        source, record, field.key,
        std::string("expected ") + type_label(field.type) + ", got " + value.type_name());
  check_range(field, value, source, record);
  if (!field.allowed.empty() && field.type == Type::String &&
      std::find(field.allowed.begin(), field.allowed.end(), value.get<std::string>()) ==
          field.allowed.end()) {
    std::string options;
    for (const auto& a : field.allowed)
      options += (options.empty() ? "" : ", ") + ("\"" + a + "\"");
    throw DataError(source, record, field.key,
                    "expected one of " + options + ", got \"" + value.get<std::string>() + "\"");
  }
}

// A number the command line gives that a double cannot hold (1e999, 1e-400) is an error of
// that --set, not a string value or a silent 0.
void check_number_text(const std::string& text, const std::string& assignment,
                       const std::string& key) {
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (end == text.c_str() || *end != '\0' || errno != ERANGE) return;
  if (std::fabs(v) >= 1)
    throw DataError("--set", assignment, key,
                    "number " + text + " overflows (magnitude at most 1.8e308)");
  if (v == 0)
    throw DataError("--set", assignment, key,
                    "number " + text + " underflows to 0 (smallest magnitude 2.2e-308)");
}

// back_translation.* with the rest of the recipe: the keys a speaker run needs beside it.
void check_back_translation(const Recipe& r) {
  const auto& bt = r.back_translation;
  auto require = [&r](bool ok, const char* key, const std::string& problem) {
    if (!ok) throw recipe_error(r, key, problem);
  };
  require(bt.real_ml_weight >= 0, "back_translation.real_ml_weight", "expected >= 0");
  require(bt.augmented_ml_weight >= 0, "back_translation.augmented_ml_weight", "expected >= 0");
  require(bt.enabled() || bt.listener_run.empty(), "back_translation.listener_run",
          "a listener to start back-translation from, but no back_translation.speaker_run");
  if (!bt.enabled()) return;
  require(!r.augmentation.empty(), "data.augmentation",
          "back-translation draws its paths from data.augmentation (e.g. the world's "
          "R2R_aug_paths.json)");
  require(r.pretrain_iters == 0, "train.pretrain_iters",
          "back-translation mixes real and augmented batches itself: set 0");
  require(!r.features.empty(), "back_translation.speaker_run",
          "environmental dropout masks the visual features: set data.features");
}

// The schema-checked document's values into the struct (enums parsed, train.seed >= 0).
Recipe read_values(const json& doc, const std::string& source,
                   const std::map<std::string, std::string>& set_by) {
  Recipe r;
  r.resolved = doc;
  r.source = source;
  r.set_by = set_by;
  r.name = doc["name"];
  r.agent_kind = doc["agent"]["kind"];
  const auto& d = doc["data"];
  r.data_dir = d["dir"];
  r.connectivity = d["connectivity"];
  r.features = d["features"];
  r.train_split = d["train_split"];
  r.val_splits = d["val_splits"].get<std::vector<std::string>>();
  r.max_train_episodes = d["max_train_episodes"];
  r.max_val_episodes = d["max_val_episodes"];
  r.augmentation = d["augmentation"];
  const auto& t = doc["tokenizer"];
  r.tokenizer_kind = enum_at<TokenizerKind>(t["kind"], "tokenizer.kind");
  r.vocab_size = t["vocab_size"];
  r.min_count = t["min_count"];
  r.max_instruction_length = t["max_length"];
  r.vocabulary = t["vocabulary"];
  r.tokenizer_convention =
      data::parse_vocabulary_convention(t["convention"].get<std::string>(), source);
  r.speaker_rule = enum_at<SpeakerRule>(doc["decode"]["speaker_rule"], "decode.speaker_rule");
  const auto& m = doc["model"];
  r.word_embedding = m["word_embedding"];
  r.word_vectors = m["word_vectors"];
  r.freeze_word_vectors = m["freeze_word_vectors"];
  r.action_embedding = m["action_embedding"];
  r.hidden = m["hidden"];
  r.dropout = m["dropout"];
  r.visual_projection = m["visual_projection"];
  r.feature_dropout = m["feature_dropout"];
  r.subout = enum_at<Subout>(m["subout"], "model.subout");
  const auto& c = doc["causal"];
  r.causal = c["enabled"];
  r.causal_alpha = c["alpha"];
  r.causal_attach = enum_at<CausalAttachment>(c["attach"], "causal.attach");
  r.causal_target = enum_at<CausalTarget>(c["target"], "causal.target");
  r.causal_diagnostic_interval = c["diagnostic_interval"];
  const auto& o = doc["train"];
  r.feedback = enum_at<Feedback>(o["feedback"], "train.feedback");
  r.optimizer = enum_at<Optimizer>(o["optimizer"], "train.optimizer");
  r.ml_weight = o["ml_weight"];
  r.grad_clip = o["grad_clip"];
  r.momentum = o["momentum"];
  r.lr = o["lr"];
  r.lr_schedule = enum_at<LrSchedule>(o["lr_schedule"], "train.lr_schedule");
  r.weight_decay = o["weight_decay"];
  r.batch_size = o["batch_size"];
  r.iters = o["iters"];
  r.pretrain_iters = o["pretrain_iters"];
  r.val_interval = o["val_interval"];
  r.max_episode_len = o["max_episode_len"];
  std::int64_t seed = o["seed"];
  r.threads = o["threads"];
  r.device = o["device"];
  const auto& bt = doc["back_translation"];
  r.back_translation.speaker_run = bt["speaker_run"];
  r.back_translation.listener_run = bt["listener_run"];
  r.back_translation.mask_scope =
      enum_at<MaskScope>(bt["mask_scope"], "back_translation.mask_scope");
  r.back_translation.real_ml_weight = bt["real_ml_weight"];
  r.back_translation.augmented_ml_weight = bt["augmented_ml_weight"];
  r.zero_vision = doc["ablation"]["zero_vision"];
  r.empty_instruction = doc["ablation"]["empty_instruction"];
  if (seed < 0) throw recipe_error(r, "train.seed", "expected >= 0");
  r.seed = static_cast<std::uint64_t>(seed);
  return r;
}

// Ranges and the combinations every agent shares (an agent's own: agents::check_recipe).
void check_values(const Recipe& r) {
  auto require = [&r](bool ok, const char* key, const std::string& problem) {
    if (!ok) throw recipe_error(r, key, problem);
  };
  require(r.batch_size >= 1, "train.batch_size", "expected >= 1");
  require(r.iters >= 0, "train.iters", "expected >= 0");
  require(r.pretrain_iters >= 0 && r.pretrain_iters <= r.iters, "train.pretrain_iters",
          "expected 0 to train.iters (" + std::to_string(r.iters) + ")");
  require(r.pretrain_iters == 0 || !r.augmentation.empty(), "data.augmentation",
          "train.pretrain_iters > 0 pre-trains on train + augmentation: give the file");
  require(r.val_interval >= 1, "train.val_interval", "expected >= 1");
  require(r.max_episode_len >= 1 && r.max_episode_len <= kMaxEpisodeLen, "train.max_episode_len",
          "expected 1 to " + std::to_string(kMaxEpisodeLen) +
              " decoder steps (memory grows with every step kept for the backward pass), got " +
              std::to_string(r.max_episode_len));
  require(r.threads >= 1 && r.threads <= kMaxThreads, "train.threads",
          "expected 1 to " + std::to_string(kMaxThreads) + " threads, got " +
              std::to_string(r.threads));
  require(r.lr > 0, "train.lr", "expected > 0");
  require(r.weight_decay >= 0, "train.weight_decay", "expected >= 0");
  require(r.dropout >= 0 && r.dropout < 1, "model.dropout", "expected a value in [0, 1)");
  require(r.feature_dropout >= 0 && r.feature_dropout < 1, "model.feature_dropout",
          "expected a value in [0, 1)");
  require(r.ml_weight >= 0, "train.ml_weight", "expected >= 0");
  require(r.grad_clip >= 0, "train.grad_clip", "expected >= 0 (0 = no clipping)");
  require(r.causal_alpha >= 0, "causal.alpha", "expected >= 0");
  require(r.momentum >= 0, "train.momentum", "expected >= 0");
  require(r.visual_projection >= 0, "model.visual_projection", "expected >= 0 (0 = off)");
  require(r.causal_diagnostic_interval >= 1, "causal.diagnostic_interval", "expected >= 1");
  require(!(r.causal && r.causal_attach == CausalAttachment::kVisualProjection &&
            r.visual_projection == 0),
          "model.visual_projection",
          "causal.attach \"visual_projection\" needs a projection size > 0");
  const bool words = r.tokenizer_kind == TokenizerKind::kWord;
  require(r.word_vectors.empty() || words, "model.word_vectors",
          "word vectors are looked up by word: they need tokenizer.kind \"word\"");
  require(r.max_instruction_length >= 1, "tokenizer.max_length", "expected >= 1");
  require(r.vocabulary.empty() || words, "tokenizer.vocabulary",
          "a vocabulary file is a word vocabulary: it needs tokenizer.kind \"word\"");
  require(r.tokenizer_convention == data::VocabularyConvention::kVln || words,
          "tokenizer.convention",
          "the reference conventions place a word vocabulary's start token: they need "
          "tokenizer.kind \"word\"");
  require(r.min_count >= 1, "tokenizer.min_count", "expected >= 1");
  require(words || r.vocab_size >= 8, "tokenizer.vocab_size", "expected >= 8 for sentencepiece");
  require(r.max_train_episodes >= 0, "data.max_train_episodes", "expected >= 0");
  require(r.max_val_episodes >= 0, "data.max_val_episodes", "expected >= 0");
  require(!r.data_dir.empty(), "data.dir", "expected a dataset directory");
  require(r.device == "cpu" || r.device == "cuda" || r.device.rfind("cuda:", 0) == 0,
          "train.device", "expected \"cpu\", \"cuda\" or \"cuda:N\", got \"" + r.device + "\"");
  require(!(r.causal && r.features.empty()), "causal.enabled",
          "the causal module predicts the next view feature, so it needs data.features "
          "(no-vision mode has none)");
  check_back_translation(r);
}

Recipe to_struct(const json& doc, const std::string& source,
                 const std::map<std::string, std::string>& set_by) {
  Recipe r = read_values(doc, source, set_by);
  check_values(r);
  return r;
}

}  // namespace

std::string to_string(TokenizerKind v) {
  return name_at("tokenizer.kind", static_cast<int>(v));
}
std::string to_string(data::VocabularyConvention v) {
  return data::to_string(v);
}
std::string to_string(SpeakerRule v) {
  return name_at("decode.speaker_rule", static_cast<int>(v));
}
std::string to_string(Subout v) {
  return name_at("model.subout", static_cast<int>(v));
}
std::string to_string(CausalAttachment v) {
  return name_at("causal.attach", static_cast<int>(v));
}
std::string to_string(CausalTarget v) {
  return name_at("causal.target", static_cast<int>(v));
}
std::string to_string(Feedback v) {
  return name_at("train.feedback", static_cast<int>(v));
}
std::string to_string(Optimizer v) {
  return name_at("train.optimizer", static_cast<int>(v));
}
std::string to_string(LrSchedule v) {
  return name_at("train.lr_schedule", static_cast<int>(v));
}
std::string to_string(MaskScope v) {
  return name_at("back_translation.mask_scope", static_cast<int>(v));
}

DataError recipe_error(const Recipe& recipe, const std::string& key, const std::string& problem) {
  auto it = recipe.set_by.find(key);
  if (it != recipe.set_by.end()) return DataError("--set", it->second, key, problem);
  return DataError(recipe.source, "", key, problem);
}

json default_recipe() {
  json doc = json::object();
  for (const auto& f : schema()) slot(doc, f.key) = f.default_value;
  return doc;
}

void apply_override(json& doc, const std::string& assignment) {
  auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0)
    throw DataError("--set", assignment, "", "expected key=value, e.g. train.iters=200");
  std::string key = assignment.substr(0, eq), text = assignment.substr(eq + 1);
  const Field* field = find_field(key);
  if (!field) {
    auto [section, name] = split_key(key);
    std::string hint = known_keys_hint(section);
    throw DataError("--set", assignment, key,
                    "unknown recipe key" +
                        (hint.empty() ? std::string("") : "; known in this section: " + hint));
  }
  check_number_text(text, assignment, key);
  json value = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (value.is_discarded()) value = text;  // bare words are strings: train.feedback=sample
  if (field->type == Type::String && !value.is_string()) value = text;  // name=123 is a string
  check_value(*field, value, "--set", assignment);
  slot(doc, key) = value;
}

Recipe parse_recipe(const json& user, const std::string& source,
                    const std::vector<std::string>& overrides) {
  if (!user.is_object())
    throw DataError(source, "", "", std::string("expected a JSON object, got ") + user.type_name());
  json doc = default_recipe();
  for (const auto& [top, value] : user.items()) {
    if (find_field(top)) {  // top-level scalar key ("name")
      check_value(*find_field(top), value, source, "");
      doc[top] = value;
      continue;
    }
    if (!doc.contains(top) || !doc[top].is_object())
      throw DataError(source, "", top,
                      "unknown recipe section (expected name, agent, data, tokenizer, decode, "
                      "model, causal, train, back_translation, ablation)");
    if (!value.is_object())
      throw DataError(source, "", top, std::string("expected an object, got ") + value.type_name());
    for (const auto& [name, v] : value.items()) {
      std::string key = top + "." + name;
      const Field* field = find_field(key);
      if (!field)
        throw DataError(source, "", key, "unknown recipe key; known: " + known_keys_hint(top));
      check_value(*field, v, source, "");
      doc[top][name] = v;
    }
  }
  std::map<std::string, std::string> set_by;
  for (const auto& o : overrides) {
    apply_override(doc, o);
    set_by[o.substr(0, o.find('='))] = o;
  }
  // Integers given for float fields stay numbers; normalise so the resolved file is stable.
  for (const auto& f : schema())
    if (f.type == Type::Float) slot(doc, f.key) = lookup(doc, f.key).get<double>();
  return to_struct(doc, source, set_by);
}

Recipe load_recipe(const std::string& path, const std::vector<std::string>& overrides) {
  return parse_recipe(io::read_json(path), path, overrides);
}

std::string recipe_schema_markdown() {
  std::ostringstream out;
  out << "| key | type | default | meaning |\n|---|---|---|---|\n";
  for (const auto& f : schema()) {
    out << "| `" << f.key << "` | " << type_label(f.type);
    if (!f.allowed.empty()) {
      out << " (";
      for (std::size_t i = 0; i < f.allowed.size(); ++i)
        out << (i ? " \\| " : "") << "`" << f.allowed[i] << "`";
      out << ")";
    }
    out << " | `" << f.default_value.dump() << "` | " << f.doc << " |\n";
  }
  return out.str();
}

}  // namespace vln::recipe
