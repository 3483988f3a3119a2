#include "vln/train/trainer.hpp"

#include <dlfcn.h>
#ifdef __GLIBC__
#include <malloc.h>
#endif
#include <ATen/Version.h>
#include <torch/version.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <limits>
#include <map>
#include <optional>
#include <sstream>
#include <thread>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/core/progress.hpp"
#include "vln/core/rng.hpp"
#include "vln/data/dataset.hpp"
#include "vln/train/run_lock.hpp"
#include "vln/train/selection.hpp"
#include "vln/viz/pictures.hpp"

namespace fs = std::filesystem;
using nlohmann::json;

namespace vln::train {
namespace {

std::string hex64(std::uint64_t v) {
  std::ostringstream out;
  out << std::hex << std::setw(16) << std::setfill('0') << v;
  return out.str();
}

torch::Device parse_device(const Recipe& recipe) {
  torch::Device device(torch::kCPU);
  try {
    device = torch::Device(recipe.device);
  } catch (const c10::Error&) {
    throw recipe_error(recipe, "train.device", "not a device: \"" + recipe.device + "\"");
  }
  if (device.is_cuda() && !torch::cuda::is_available())
    throw recipe_error(recipe, "train.device",
                       "\"" + recipe.device + "\" requested but this LibTorch has no usable CUDA");
  return device;
}

// Seed of iteration `iter`'s torch RNG (dropout, sampling): a function of (seed, iter) only,
// so a resumed run draws exactly what the uninterrupted run drew.
std::uint64_t iteration_seed(std::uint64_t seed, std::int64_t iter) {
  return stable_hash("seed " + std::to_string(seed) + " iter " + std::to_string(iter)) >> 1;
}

std::string run_command(const std::string& command) {
  std::string out;
  if (FILE* pipe = popen(command.c_str(), "r")) {
    char buf[256];
    while (std::fgets(buf, sizeof buf, pipe)) out += buf;
    if (pclose(pipe) != 0) out.clear();
  }
  while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
  return out;
}

std::string git_revision() {
#ifdef VLN_TRAIN_SOURCE_DIR
  std::string rev = run_command("git -C '" VLN_TRAIN_SOURCE_DIR "' rev-parse HEAD 2>/dev/null");
#else
  std::string rev = run_command("git rev-parse HEAD 2>/dev/null");
#endif
  return rev.empty() ? "unknown" : rev;
}

// The vector unit LibTorch's CPU kernels dispatch to (DEFAULT, AVX2, AVX512): results depend on
// it in the last digits, so a rerun elsewhere is compared knowing it. LibTorch 1.13 exports no
// getter, but its configuration report names it.
std::string torch_cpu_capability() {
  std::istringstream config(at::show_config());
  const std::string key = "CPU capability usage:";
  for (std::string line; std::getline(config, line);) {
    auto at = line.find(key);
    if (at == std::string::npos) continue;
    auto value = line.substr(at + key.size());
    value.erase(0, value.find_first_not_of(' '));
    return value;
  }
  return "unknown";
}

// The BLAS LibTorch calls: OpenBLAS names its version, build and kernel core; another library
// (the reference BLAS, MKL) is recorded as unidentified.
json blas_info() {
  using GetText = char* (*)();
  auto config = reinterpret_cast<GetText>(dlsym(RTLD_DEFAULT, "openblas_get_config"));
  auto core = reinterpret_cast<GetText>(dlsym(RTLD_DEFAULT, "openblas_get_corename"));
  if (!config) return {{"library", "not OpenBLAS (openblas_get_config not found)"}};
  return {{"library", "OpenBLAS"},
          {"config", std::string(config())},
          {"core", core ? std::string(core()) : std::string("unknown")}};
}

json build_info(const Recipe& recipe) {
  json info;
#if defined(__clang__)
  info["compiler"] = std::string("clang ") + __clang_version__;
#elif defined(__GNUC__)
  info["compiler"] = std::string("gcc ") + __VERSION__;
#else
  info["compiler"] = "unknown";
#endif
#ifdef VLN_BUILD_TYPE
  info["build_type"] = VLN_BUILD_TYPE;
#else
  info["build_type"] = "unknown";
#endif
  info["torch_version"] = TORCH_VERSION;
  info["torch_cpu_capability"] = torch_cpu_capability();
  const char* requested = std::getenv("ATEN_CPU_CAPABILITY");
  info["aten_cpu_capability_env"] = requested ? json(requested) : json(nullptr);
  info["blas"] = blas_info();
  info["torch_threads"] = torch::get_num_threads();
  info["recipe_threads"] = recipe.threads;
  info["device"] = recipe.device;
  return info;
}

// The selected validation of a checkpoint's trainer state; checkpoints written before the
// selection rule kept only the SR, which then wins ties on nothing (NE unknown).
std::optional<ValidationScore> restore_selected(const json& trainer, const std::string& path) {
  try {
    auto it = trainer.find("selected");
    if (it != trainer.end() && it->is_object()) return ValidationScore::from_json(*it);
    if (trainer.value("best_sr", -1.0) < 0) return std::nullopt;
    ValidationScore old;
    old.iteration = trainer.value("best_iteration", std::int64_t{0});
    old.success_rate = trainer.value("best_sr", -1.0);
    old.nav_error = std::numeric_limits<double>::infinity();
    return old;
  } catch (const json::exception& e) {
    throw DataError(path, "checkpoint", "trainer.selected",
                    std::string("malformed selection state: ") + e.what());
  }
}

// log.jsonl's closing record: the selected checkpoint beside the last validated one, and why.
json selection_record(const std::string& split, const ValidationScore& selected,
                      const ValidationScore& last) {
  return {{"type", "selection"},
          {"iter", last.iteration},
          {"split", split},
          {"rule", kSelectionRule},
          {"selected", selected.to_json()},
          {"last", last.to_json()},
          {"selected_sr_standard_error",
           success_rate_standard_error(selected.success_rate, selected.episodes)}};
}

// Training diverged at `iteration`: the error names the iteration, the learning rate and what
// became of the checkpoints, blamed on train.lr where the recipe (or --set) gave it.
DataError divergence_error(const Recipe& recipe, std::int64_t iteration, const std::string& what,
                           double lr, std::int64_t last_checkpoint) {
  std::ostringstream problem;
  problem << "training diverged at iteration " << iteration << ": " << what << " (learning rate "
          << lr << ", train.lr " << recipe.lr << "); "
          << (last_checkpoint >= 0 ? "checkpoints/last.pt (iteration " +
                                         std::to_string(last_checkpoint) + ") is left as it was"
                                   : std::string("no checkpoint was written"))
          << "; lower train.lr and train again";
  return recipe_error(recipe, "train.lr", problem.str());
}

bool all_finite(const RolloutLosses& losses) {
  return std::isfinite(losses.total.item<double>()) && std::isfinite(losses.il.item<double>()) &&
         std::isfinite(losses.causal.item<double>());
}

bool parameters_finite(models::Seq2SeqModel& model) {
  for (const auto& p : model->parameters())
    if (!torch::isfinite(p).all().item<bool>()) return false;
  return true;
}

// An empty validation split would score 0/0; refuse it before training, naming the file.
std::vector<data::Episode> validation_episodes(const Workspace& ws, const std::string& split) {
  auto episodes = ws.split_episodes(split);
  if (episodes.empty())
    throw DataError(ws.split_path(split), "", split,
                    "the validation split has no episodes (data.val_splits)");
  return episodes;
}

struct RecipeChange {
  std::string key;
  json old_value, new_value;
};

// Accepted changes are kept: recipe.json becomes the new resolved recipe, and run.json's
// "resume_changes" lists every change with the iteration it took effect at.
void record_changes(const std::string& run_dir, const Recipe& recipe,
                    const std::vector<RecipeChange>& changes, std::int64_t iteration) {
  io::write_file_atomic(run_dir + "/recipe.json", recipe.resolved.dump(2) + "\n");
  const std::string run_path = run_dir + "/run.json";
  json run = io::exists(run_path) ? io::read_json(run_path) : json::object();
  if (!run.contains("resume_changes") || !run["resume_changes"].is_array())
    run["resume_changes"] = json::array();
  for (const auto& change : changes) {
    run["resume_changes"].push_back({{"key", change.key},
                                     {"old", change.old_value},
                                     {"new", change.new_value},
                                     {"iteration", iteration}});
    VLN_INFO("--allow-change " << change.key << ": " << change.old_value.dump() << " -> "
                               << change.new_value.dump() << " from iteration " << iteration);
  }
  io::write_file_atomic(run_path, run.dump(2) + "\n");
}

// Every key whose value differs between the run's recipe.json and the recipe given to --resume.
std::vector<RecipeChange> recipe_changes(const json& saved, const json& now) {
  std::vector<RecipeChange> out;
  for (const auto& [section, values] : now.items()) {
    if (!values.is_object()) {
      if (saved.value(section, json()) != values)
        out.push_back({section, saved.value(section, json()), values});
      continue;
    }
    const json old_values = saved.value(section, json::object());
    for (const auto& [key, v] : values.items())
      if (old_values.value(key, json()) != v)
        out.push_back({section + "." + key, old_values.value(key, json()), v});
  }
  return out;
}

// The changes --resume may make: only those the user named with --allow-change (which must be
// recipe keys); any other changed key is refused, naming it and both values.
std::vector<RecipeChange> accepted_changes(const json& saved, const json& now,
                                           const std::vector<std::string>& allowed,
                                           const std::string& recipe_path) {
  const json defaults = default_recipe();
  for (const auto& key : allowed) {
    auto dot = key.find('.');
    const bool known = dot == std::string::npos
                           ? defaults.contains(key) && !defaults[key].is_object()
                           : defaults.contains(key.substr(0, dot)) &&
                                 defaults[key.substr(0, dot)].contains(key.substr(dot + 1));
    if (!known)
      throw DataError("--allow-change", key, key, "not a recipe key (vln_train --schema)");
  }
  auto changes = recipe_changes(saved, now);
  for (const auto& change : changes)
    if (std::find(allowed.begin(), allowed.end(), change.key) == allowed.end())
      throw DataError(recipe_path, "", change.key,
                      "is " + change.old_value.dump() + " in the run but " +
                          change.new_value.dump() +
                          " in the recipe/--set given to --resume; pass --allow-change " +
                          change.key + " to resume with the new value");
  return changes;
}

// Append-only JSONL log. On resume, lines after the checkpoint's iteration (written by the
// interrupted run after its last checkpoint) are dropped so the log reads as one clean run.
class JsonlLog {
 public:
  JsonlLog(const std::string& path, bool resume, std::int64_t keep_through) : path_(path) {
    if (resume && io::exists(path)) {
      std::istringstream in(io::read_file(path));
      std::string line, kept;
      while (std::getline(in, line)) {
        auto j = json::parse(line, nullptr, false);
        // A finished run's closing selection record is written anew when the run continues.
        if (j.is_discarded() || j.value("iter", std::int64_t{0}) > keep_through ||
            j.value("type", "") == "selection")
          continue;
        kept += line + "\n";
      }
      io::write_file_atomic(path, kept);
    } else {
      io::write_file_atomic(path, "");
    }
    out_.open(path, std::ios::app);
    if (!out_) throw DataError(path, "", "", "cannot open the log for writing");
  }
  void write(const json& j) {
    out_ << j.dump() << "\n";
    out_.flush();
  }

 private:
  std::string path_;
  std::ofstream out_;
};

json summary_json(const eval::Summary& s) {
  return {{"episodes", s.episodes}, {"sr", s.success_rate},
          {"spl", s.spl},           {"ne", s.nav_error},
          {"osr", s.oracle_rate},   {"tl", s.trajectory_length},
          {"steps", s.steps},       {"ndtw", s.ndtw},
          {"sdtw", s.sdtw},         {"cls", s.cls}};
}

std::vector<const data::Episode*> pointers(const std::vector<data::Episode>& episodes,
                                           std::size_t begin, std::size_t end) {
  std::vector<const data::Episode*> out;
  for (std::size_t i = begin; i < end; ++i) out.push_back(&episodes[i]);
  return out;
}

std::vector<eval::AgentResult> decode_split(Seq2SeqAgent& agent, EnvBatch& env,
                                            const std::vector<data::Episode>& episodes,
                                            std::size_t batch_size, ProgressBar* bar) {
  std::vector<eval::AgentResult> results;
  results.reserve(episodes.size());
  for (std::size_t begin = 0; begin < episodes.size(); begin += batch_size) {
    std::size_t end = std::min(episodes.size(), begin + batch_size);
    auto batch = agent.decode_greedy(env, pointers(episodes, begin, end));
    for (auto& r : batch) results.push_back(std::move(r));
    if (bar) bar->tick(static_cast<std::int64_t>(end - begin));
  }
  return results;
}

}  // namespace

// ---- threads and allocator ------------------------------------------------------------------
void configure_runtime(int threads) {
#ifdef __GLIBC__
  // Rollouts allocate and free the same multi-MiB activations every step. With glibc's
  // defaults those go back to the kernel (mmap / heap trim) and every reuse page-faults again:
  // ~20 % of a training step here (perf). Keep them in the heap instead (measured side by
  // side: 25 iterations at batch 32 take 0.81x the time).
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
#endif
  const unsigned cores = std::thread::hardware_concurrency();
  if (cores > 0 && static_cast<unsigned>(threads) > cores)
    VLN_WARN("train.threads " << threads << " is more than the " << cores
                              << " hardware threads: the extra ones only contend");
  torch::set_num_threads(std::max(1, threads));
  // OpenBLAS (used by LibTorch's CPU BLAS on Debian) keeps its own pool; two pools on two
  // cores oversubscribe (measured ~2x slower). Looked up dynamically: absent under MKL/CUDA.
  using SetThreads = void (*)(int);
  if (auto fn = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads")))
    fn(1);
}

// ---- Seq2SeqAgent -------------------------------------------------------------------------
Seq2SeqAgent::Seq2SeqAgent(const Recipe& recipe, const data::Tokenizer& tokenizer, int feature_dim,
                           torch::Device device)
    : recipe_(recipe), tokenizer_(tokenizer), feature_dim_(feature_dim), device_(device) {
  models::Seq2SeqConfig config;
  config.vocab_size = tokenizer.vocab_size();
  config.word_embedding = recipe.word_embedding;
  config.action_embedding = recipe.action_embedding;
  config.hidden = recipe.hidden;
  config.feature_dim = feature_dim;
  config.dropout = recipe.dropout;
  config.causal = recipe.causal;
  config.causal_alpha = recipe.causal_alpha;
  torch::manual_seed(recipe.seed);
  model_ = models::Seq2SeqModel(config);
  model_->to(device_);
}

std::vector<std::int64_t> Seq2SeqAgent::encode(const std::string& instruction) const {
  return data::encode_seq2seq(tokenizer_, recipe_.empty_instruction ? "" : instruction,
                              recipe_.max_instruction_length);
}

torch::Tensor Seq2SeqAgent::features(const EnvBatch& env) const {
  if (feature_dim_ == 0) return {};
  auto n = static_cast<std::int64_t>(env.size());
  if (recipe_.zero_vision)
    return torch::zeros({n, feature_dim_}, torch::TensorOptions().device(device_));
  auto cpu = torch::empty({n, feature_dim_}, torch::kFloat);
  float* dst = cpu.data_ptr<float>();
  for (std::size_t i = 0; i < env.size(); ++i)
    std::memcpy(dst + i * static_cast<std::size_t>(feature_dim_), env.observations()[i].feature,
                sizeof(float) * static_cast<std::size_t>(feature_dim_));
  return cpu.to(device_);
}

RolloutLosses Seq2SeqAgent::train_rollout(EnvBatch& env,
                                          const std::vector<const data::Episode*>& episodes,
                                          const std::string& feedback) {
  return rollout(env, episodes, feedback, true, nullptr);
}

std::vector<eval::AgentResult> Seq2SeqAgent::decode_greedy(
    EnvBatch& env, const std::vector<const data::Episode*>& episodes) {
  torch::NoGradGuard no_grad;
  bool was_training = model_->is_training();
  model_->eval();
  std::vector<eval::AgentResult> results;
  rollout(env, episodes, "argmax", false, &results);
  model_->train(was_training);
  return results;
}

RolloutLosses Seq2SeqAgent::rollout(EnvBatch& env,
                                    const std::vector<const data::Episode*>& episodes,
                                    const std::string& feedback, bool train,
                                    std::vector<eval::AgentResult>* results) {
  using namespace models;
  const auto batch = static_cast<std::int64_t>(episodes.size());
  std::vector<std::vector<std::int64_t>> sequences;
  for (const auto* ep : episodes) sequences.push_back(encode(ep->instruction));
  auto [tokens, lengths] = pad_tokens(sequences);
  auto encoded = model_->encoder->forward(tokens.to(device_), lengths);
  auto h = encoded.h0, c = encoded.c0;

  env.reset(episodes);
  if (results) {
    results->assign(episodes.size(), {});
    for (std::size_t i = 0; i < episodes.size(); ++i) {
      (*results)[i].instr_id = episodes[i]->instr_id;
      (*results)[i].trajectory.push_back(trajectory_point(env.observations()[i]));
    }
  }
  std::vector<bool> ended(episodes.size(), false);
  auto long_options = torch::TensorOptions().dtype(torch::kLong);
  auto prev_action = torch::full({batch}, kStart, long_options).to(device_);
  auto feature = features(env);
  RolloutLosses losses;
  losses.il = torch::zeros({}, torch::TensorOptions().device(device_));
  std::unique_ptr<CausalLoss> causal;
  if (model_->causal) causal = std::make_unique<CausalLoss>(model_->causal);

  for (int t = 0; t < recipe_.max_episode_len; ++t) {
    const auto& obs = env.observations();
    auto out = model_->decoder->forward(prev_action, feature, h, c, encoded);
    h = out.h;
    c = out.c;
    std::vector<std::int64_t> nav_counts(episodes.size()), targets(episodes.size());
    for (std::size_t i = 0; i < episodes.size(); ++i) {
      nav_counts[i] = obs[i].navigable_count;
      targets[i] = ended[i] ? std::int64_t{kIgnore} : obs[i].teacher_action;
    }
    auto nav = torch::tensor(nav_counts, long_options);
    auto target = torch::tensor(targets, long_options);
    auto logits = mask_forward(out.logits, nav);
    if (train) {
      losses.il =
          losses.il + torch::nn::functional::cross_entropy(
                          logits, target.to(device_),
                          torch::nn::functional::CrossEntropyFuncOptions().ignore_index(kIgnore));
    }
    torch::Tensor action;
    if (feedback == "teacher") {
      action = target;
    } else if (feedback == "sample") {
      action = torch::multinomial(torch::softmax(logits.detach(), 1), 1).squeeze(1).to(torch::kCPU);
    } else {
      VLN_CHECK(feedback == "argmax", "feedback " << feedback);
      action = logits.detach().argmax(1).to(torch::kCPU);
    }
    auto chosen = action.accessor<std::int64_t, 1>();
    std::vector<std::int64_t> env_actions(episodes.size(), -1);
    std::vector<std::int64_t> next_inputs(episodes.size(), kIgnore);
    std::vector<std::uint8_t> valid_rows(episodes.size(), 0);
    for (std::size_t i = 0; i < episodes.size(); ++i) {
      if (ended[i]) continue;
      std::int64_t a = chosen[static_cast<std::int64_t>(i)];
      next_inputs[i] = a;
      if (a == kEnd) {
        ended[i] = true;
      } else {
        env_actions[i] = a;
        valid_rows[i] = 1;  // transition t -> t+1 with a real action
      }
    }
    auto next_input = torch::tensor(next_inputs, long_options);
    auto valid =
        torch::tensor(std::vector<std::int64_t>(valid_rows.begin(), valid_rows.end()), long_options)
            .to(torch::kBool);
    env.step(env_actions);
    auto next_feature = features(env);
    auto next_input_device = next_input.to(device_);
    if (causal && train)
      causal->add(feature, model_->decoder->embed_action(next_input_device), next_feature,
                  valid.to(device_));
    if (results) {
      for (std::size_t i = 0; i < episodes.size(); ++i)
        if (!ended[i] && env_actions[i] >= 0)
          (*results)[i].trajectory.push_back(trajectory_point(env.observations()[i]));
    }
    prev_action = next_input_device;
    feature = next_feature;
    losses.steps = t + 1;
    if (std::all_of(ended.begin(), ended.end(), [](bool e) { return e; })) break;
  }
  if (causal) {
    losses.causal = causal->mean();
    losses.causal_transitions = causal->valid_transitions();
    losses.total = losses.il + causal->weighted();
  } else {
    losses.causal = torch::zeros({}, torch::TensorOptions().device(device_));
    losses.total = losses.il;
  }
  return losses;
}

// ---- Workspace ----------------------------------------------------------------------------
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

  if (!tokenizer_file.empty()) {
    tokenizer = data::load_tokenizer(recipe.tokenizer_kind, tokenizer_file);
    return;
  }
  std::vector<std::string> sentences;
  for (const auto& ep : train_episodes) sentences.push_back(ep.instruction);
  if (recipe.tokenizer_kind == "word") {
    tokenizer = std::make_unique<data::WordTokenizer>(
        data::WordTokenizer::build(sentences, recipe.min_count));
  } else {
    // Trained afresh (deterministic: single-threaded, unshuffled) and kept only in the run dir:
    // the dataset stays read-only and byte-identical.
    tokenizer = std::make_unique<data::SentencePieceTokenizer>(
        data::SentencePieceTokenizer::train(sentences, recipe.vocab_size));
  }
}

ModelSignature Workspace::signature() const {
  ModelSignature s;
  s.vocab_size = tokenizer->vocab_size();
  s.tokenizer_fingerprint = tokenizer->fingerprint();
  s.tokenizer_kind = tokenizer->kind();
  s.feature_dim = feature_dim();
  s.word_embedding = recipe.word_embedding;
  s.action_embedding = recipe.action_embedding;
  s.hidden = recipe.hidden;
  s.causal = recipe.causal;
  s.dataset_fingerprint = dataset_fingerprint;
  return s;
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

// ---- training -----------------------------------------------------------------------------
TrainSummary train_run(const Recipe& recipe_in, const TrainOptions& options) {
  auto started = std::chrono::steady_clock::now();
  VLN_CHECK(!options.run_dir.empty(), "no run dir");
  io::ensure_writable_dir(options.run_dir);
  io::ensure_writable_dir(options.run_dir + "/checkpoints");
  RunLock lock(options.run_dir);  // one trainer per run dir, held to the end
  const std::string last_path = options.run_dir + "/checkpoints/last.pt";
  const std::string best_path = options.run_dir + "/checkpoints/best_val_unseen.pt";
  const std::string recipe_path = options.run_dir + "/recipe.json";

  if (!options.resume && io::exists(last_path))
    throw DataError(options.run_dir, "", "--out",
                    "already holds a trained run (checkpoints/last.pt); pass --resume to continue "
                    "it or choose another --out");
  std::vector<RecipeChange> changes;
  if (options.resume) {
    if (!io::exists(last_path))
      throw DataError(options.run_dir, "", "--resume", "no checkpoints/last.pt to resume from");
    changes = accepted_changes(io::read_json(recipe_path), recipe_in.resolved, options.allow_change,
                               recipe_path);
  }

  configure_runtime(recipe_in.threads);
  torch::Device device = parse_device(recipe_in);
  const std::string tokenizer_path =
      options.run_dir +
      (recipe_in.tokenizer_kind == "word" ? "/tokenizer.txt" : "/tokenizer.model");
  Workspace ws(recipe_in, options.resume ? tokenizer_path : "");
  const Recipe& recipe = ws.recipe;
  Seq2SeqAgent agent(recipe, *ws.tokenizer, ws.feature_dim(), device);
  auto& model = agent.model();
  torch::optim::Adam optimizer(
      model->parameters(), torch::optim::AdamOptions(recipe.lr).weight_decay(recipe.weight_decay));
  EpisodeBatcher batcher(ws.train_episodes.size(), recipe.seed);

  // Validation splits, loaded once (before anything is written: an empty one is refused).
  std::string selection_split = recipe.val_splits.empty() ? "" : recipe.val_splits.back();
  for (const auto& s : recipe.val_splits)
    if (s == "val_unseen") selection_split = s;
  std::vector<std::pair<std::string, std::unique_ptr<eval::Evaluator>>> validators;
  for (const auto& split : recipe.val_splits)
    validators.emplace_back(
        split, std::make_unique<eval::Evaluator>(*ws.graphs, validation_episodes(ws, split),
                                                 ws.split_path(split)));
  std::int64_t start_iter = 0, last_checkpoint = -1;  // iteration in checkpoints/last.pt
  std::optional<ValidationScore> selected, last_validation;
  if (options.resume) {
    auto state = load_checkpoint(last_path, ws.signature(), *model, &optimizer);
    start_iter = last_checkpoint = state.iteration;
    if (!state.trainer.contains("batcher"))
      throw DataError(last_path, "checkpoint", "trainer.batcher",
                      "missing: cannot resume the episode order");
    batcher.restore(state.trainer["batcher"]);
    selected = restore_selected(state.trainer, last_path);
    VLN_INFO("resuming " << options.run_dir << " at iteration " << start_iter);
    if (!changes.empty()) record_changes(options.run_dir, recipe, changes, start_iter);
  } else {
    io::write_file_atomic(recipe_path, recipe.resolved.dump(2) + "\n");
    ws.tokenizer->save(tokenizer_path);
    json run = {{"seed", recipe.seed},
                {"git_revision", git_revision()},
                {"build", build_info(recipe)},
                {"command_line", options.command_line},
                {"recipe_source", recipe.source},
                {"data_dir", ws.data_dir},
                {"connectivity_dir", ws.connectivity_dir},
                {"feature_file", ws.feature_file},
                {"signature", ws.signature().to_json()},
                {"train_episodes", ws.train_episodes.size()},
                {"parameters", [&] {
                   std::int64_t n = 0;
                   for (const auto& p : model->parameters()) n += p.numel();
                   return n;
                 }()}};
    io::write_file_atomic(options.run_dir + "/run.json", run.dump(2) + "\n");
  }
  JsonlLog log(options.run_dir + "/log.jsonl", options.resume, start_iter);
  for (const auto& change : changes)
    log.write({{"type", "recipe_change"},
               {"iter", start_iter},
               {"key", change.key},
               {"old", change.old_value},
               {"new", change.new_value}});

  std::size_t capacity = static_cast<std::size_t>(recipe.batch_size);
  EnvBatch env(ws.nav_cache, ws.features.get(), capacity);

  double lr = recipe.lr;
  // A step can overflow the parameters while the loss that led to it was finite: checked
  // before a validation or checkpoint uses them.
  auto check_parameters = [&](std::int64_t iteration) {
    if (!parameters_finite(model))
      throw divergence_error(recipe, iteration, "the parameters are no longer finite", lr,
                             last_checkpoint);
  };
  auto save_state = [&](const std::string& path, std::int64_t iteration) {
    if (path == last_path) last_checkpoint = iteration;
    CheckpointState state;
    state.iteration = iteration;
    state.signature = ws.signature();
    state.trainer = {{"batcher", batcher.state()},
                     {"best_sr", selected ? selected->success_rate : -1.0},
                     {"best_iteration", selected ? selected->iteration : 0},
                     {"selected", selected ? selected->to_json() : json(nullptr)},
                     {"selection_split", selection_split}};
    state.recipe = recipe.resolved;
    save_checkpoint(path, *model, &optimizer, state);
  };

  TrainSummary summary;
  const std::int64_t end_iter = options.stop_after >= 0
                                    ? std::min<std::int64_t>(options.stop_after, recipe.iters)
                                    : recipe.iters;
  ProgressBar bar("train", recipe.iters, "it", options.progress);
  bar.start_at(start_iter);
  model->train();
  std::int64_t completed = start_iter;
  for (std::int64_t iter = start_iter; iter < end_iter; ++iter) {
    if (options.stop_signal && options.stop_signal->load() != 0) {
      summary.stopped_by_signal = options.stop_signal->load();
      break;  // checked between iterations: the last one finished is checkpointed below
    }
    torch::manual_seed(iteration_seed(recipe.seed, iter));
    lr = recipe.lr;
    if (recipe.lr_schedule == "linear")
      lr = recipe.lr * (1.0 - static_cast<double>(iter) / static_cast<double>(recipe.iters));
    for (auto& group : optimizer.param_groups())
      static_cast<torch::optim::AdamOptions&>(group.options()).lr(lr);

    auto indices = batcher.next(capacity);
    std::vector<const data::Episode*> batch;
    for (auto i : indices) batch.push_back(&ws.train_episodes[i]);
    auto losses = agent.train_rollout(env, batch, recipe.feedback);
    if (!all_finite(losses))
      throw divergence_error(recipe, iter + 1,
                             "the loss is " + std::to_string(losses.total.item<double>()), lr,
                             last_checkpoint);
    optimizer.zero_grad();
    losses.total.backward();
    try {
      optimizer.step();
    } catch (const c10::Error& e) {  // e.g. a step size beyond the float range
      throw divergence_error(
          recipe, iter + 1, std::string("the optimizer step failed: ") + e.what_without_backtrace(),
          lr, last_checkpoint);
    }

    double total = losses.total.item<double>(), il = losses.il.item<double>(),
           causal = losses.causal.item<double>();
    if (iter == start_iter) summary.first_loss_total = total;
    summary.last_loss_total = total;
    log.write({{"type", "train"},
               {"iter", iter + 1},
               {"loss_total", total},
               {"loss_il", il},
               {"loss_il_per_step", il / recipe.max_episode_len},
               {"loss_causal", causal},
               {"causal_transitions", losses.causal_transitions},
               {"steps", losses.steps},
               {"lr", lr}});
    std::ostringstream status;
    status << std::fixed << std::setprecision(3) << "loss " << total << " il " << il;
    if (recipe.causal) status << " causal " << causal;
    bar.tick(1, status.str());

    const std::int64_t done = iter + 1;
    if (done % recipe.val_interval == 0 || done == recipe.iters) {
      check_parameters(done);
      for (auto& [split, evaluator] : validators) {
        auto results = decode_split(agent, env, evaluator->episodes(), capacity, nullptr);
        auto report = evaluator->evaluate(results, "validation " + split);
        json line = summary_json(report.summary);
        line["type"] = "val";
        line["iter"] = done;
        line["split"] = split;
        log.write(line);
        VLN_INFO("iter " << done << " " << split << ": SR " << std::setprecision(3)
                         << report.summary.success_rate << " SPL " << report.summary.spl << " NE "
                         << report.summary.nav_error);
        if (split != selection_split) continue;
        ValidationScore score{done, report.summary.success_rate, report.summary.nav_error,
                              static_cast<std::int64_t>(results.size())};
        last_validation = score;
        if (replaces_selected(score, selected)) {
          selected = score;
          save_state(best_path, done);
        }
      }
      save_state(last_path, done);
      write_training_curves(options.run_dir + "/log.jsonl", options.run_dir + "/curves.png");
    }
    completed = done;
  }
  // A run stopped early (--stop-after, a signal) checkpoints where it stopped, so --resume
  // continues there.
  if (completed > start_iter && completed < recipe.iters && completed != last_checkpoint) {
    check_parameters(completed);
    save_state(last_path, completed);
  }
  bar.finish();
  if (selected && last_validation && completed > start_iter)
    log.write(selection_record(selection_split, *selected, *last_validation));
  summary.iterations = completed;
  summary.best_sr = selected ? selected->success_rate : -1.0;
  summary.best_iteration = selected ? selected->iteration : 0;
  if (last_validation) {
    summary.last_validated_sr = last_validation->success_rate;
    summary.last_validated_iteration = last_validation->iteration;
  }
  summary.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  return summary;
}

// ---- training curves ------------------------------------------------------------------------
void write_training_curves(const std::string& log_path, const std::string& png_path) {
  std::vector<double> iters, il, causal_iters, causal;
  std::map<std::string, viz::Series> sr, spl;
  std::istringstream in(io::read_file(log_path));
  std::string text;
  for (int line_no = 1; std::getline(in, text); ++line_no) {
    const std::string record = "line " + std::to_string(line_no);
    auto line = json::parse(text, nullptr, false);
    if (line.is_discarded() || !line.is_object())
      throw DataError(log_path, record, "", "not a JSON object");
    auto number = [&](const char* key) {
      auto it = line.find(key);
      if (it == line.end() || !it->is_number())
        throw DataError(log_path, record, key, "expected a number");
      return it->get<double>();
    };
    auto string = [&](const char* key) {
      auto it = line.find(key);
      if (it == line.end() || !it->is_string())
        throw DataError(log_path, record, key, "expected a string");
      return it->get<std::string>();
    };
    const auto type = string("type");
    const double iter = number("iter");
    if (type == "train") {
      iters.push_back(iter);
      il.push_back(number("loss_il_per_step"));
      if (number("causal_transitions") > 0) {
        causal_iters.push_back(iter);
        causal.push_back(number("loss_causal"));
      }
    } else if (type == "val") {
      const auto split = string("split");
      auto& a = sr[split];
      a.label = split + " SR";
      a.x.push_back(iter);
      a.y.push_back(100 * number("sr"));
      auto& b = spl[split];
      b.label = split + " SPL";
      b.x.push_back(iter);
      b.y.push_back(100 * number("spl"));
    }
  }
  // Per-iteration losses are noisy at batch 32: a trailing mean over ~1/40 of the run.
  auto smoothed = [](const std::vector<double>& y) {
    const std::size_t window = std::clamp<std::size_t>(y.size() / 40, 1, 50);
    std::vector<double> out(y.size());
    double sum = 0;
    for (std::size_t i = 0; i < y.size(); ++i) {
      sum += y[i];
      if (i >= window) sum -= y[i - window];
      out[i] = sum / static_cast<double>(std::min(i + 1, window));
    }
    return out;
  };
  std::vector<viz::Chart> charts;
  charts.push_back({"imitation loss per step, train, trailing mean",
                    "iteration",
                    "nats",
                    {{"", iters, smoothed(il)}}});
  if (!causal.empty())
    charts.push_back({"causal loss per transition, train, trailing mean",
                      "iteration",
                      "MSE",
                      {{"", causal_iters, smoothed(causal)}}});
  viz::Chart val{"greedy validation", "iteration", "%", {}};
  for (auto& [split, series] : sr) val.series.push_back(series);
  for (auto& [split, series] : spl) val.series.push_back(series);
  charts.push_back(std::move(val));
  // One x axis for all panels: iteration 0 to the last one logged.
  double last = iters.empty() ? 1.0 : iters.back();
  for (const auto& [split, series] : sr) last = std::max(last, series.x.back());
  for (auto& chart : charts) chart.x_min = 0, chart.x_max = last;
  viz::write_charts_png(png_path, charts);
}

// ---- evaluation of a run ------------------------------------------------------------------
DecodedRun decode_run(const std::string& run_dir, const std::vector<data::Episode>& episodes,
                      const std::string& checkpoint, const std::string& data_dir,
                      const std::string& connectivity, bool progress, const std::string& ablate) {
  const std::string recipe_path = run_dir + "/recipe.json";
  if (!io::exists(recipe_path))
    throw DataError(run_dir, "", "--run", "not a training run (no recipe.json)");
  std::vector<std::string> overrides;
  if (!data_dir.empty()) overrides.push_back("data.dir=" + json(data_dir).dump());
  if (!connectivity.empty()) overrides.push_back("data.connectivity=" + json(connectivity).dump());
  // The ablation flags are not part of the model signature, so the checkpoint loads as is.
  if (ablate == "vision")
    overrides.push_back("ablation.zero_vision=true");
  else if (ablate == "language")
    overrides.push_back("ablation.empty_instruction=true");
  else if (!ablate.empty())
    throw DataError(run_dir, "", "--ablate", "expected vision or language, got '" + ablate + "'");
  Recipe recipe = load_recipe(recipe_path, overrides);
  DecodedRun out;
  out.checkpoint_path = checkpoint;
  if (checkpoint.empty() || checkpoint == "best")
    out.checkpoint_path = run_dir + "/checkpoints/best_val_unseen.pt";
  if (checkpoint == "last") out.checkpoint_path = run_dir + "/checkpoints/last.pt";
  if (!io::exists(out.checkpoint_path))
    throw DataError(out.checkpoint_path, "", "--checkpoint", "no such checkpoint");
  configure_runtime(recipe.threads);
  torch::Device device = parse_device(recipe);
  std::string tokenizer_path =
      run_dir + (recipe.tokenizer_kind == "word" ? "/tokenizer.txt" : "/tokenizer.model");
  Workspace ws(recipe, tokenizer_path);
  Seq2SeqAgent agent(ws.recipe, *ws.tokenizer, ws.feature_dim(), device);
  auto state = load_checkpoint(out.checkpoint_path, ws.signature(), *agent.model(), nullptr);
  out.checkpoint_iteration = state.iteration;
  out.batch_size = recipe.batch_size;
  EnvBatch env(ws.nav_cache, ws.features.get(), static_cast<std::size_t>(recipe.batch_size));
  ProgressBar bar("decode", static_cast<std::int64_t>(episodes.size()), "episodes", progress);
  out.results =
      decode_split(agent, env, episodes, static_cast<std::size_t>(recipe.batch_size), &bar);
  bar.finish();
  out.graphs = ws.graphs;
  return out;
}

RunEvaluation evaluate_run(const std::string& run_dir, const std::string& split,
                           const std::string& checkpoint, const std::string& data_dir,
                           const std::string& connectivity, bool progress,
                           const std::string& ablate) {
  const auto results_path = eval::run_results_path(run_dir, split, checkpoint, ablate);
  if (!results_path)
    throw DataError(checkpoint, "", "checkpoint",
                    "is not a checkpoint of the run " + run_dir +
                        ": its results would be taken for that run's");
  Recipe recipe =
      load_recipe(run_dir + "/recipe.json",
                  data_dir.empty() ? std::vector<std::string>{}
                                   : std::vector<std::string>{"data.dir=" + json(data_dir).dump()});
  data::Dataset dataset(recipe.data_dir, connectivity.empty() ? recipe.connectivity : connectivity);
  auto episodes = dataset.load_episodes(split);
  auto decoded =
      decode_run(run_dir, episodes, checkpoint, data_dir, connectivity, progress, ablate);
  eval::Evaluator evaluator(*decoded.graphs, episodes, dataset.split_path(split));
  RunEvaluation out;
  out.results_path = *results_path;
  io::write_file_atomic(out.results_path, eval::write_results(decoded.results));
  out.report = evaluator.evaluate(decoded.results, out.results_path);
  out.checkpoint_path = decoded.checkpoint_path;
  out.checkpoint_iteration = decoded.checkpoint_iteration;
  return out;
}

}  // namespace vln::train
