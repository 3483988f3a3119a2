#include "vln/train/trainer.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <optional>
#include <sstream>
#include <utility>

#include "vln/agents/agent.hpp"
#include "vln/agents/envdrop/envdrop_agent.hpp"
#include "vln/agents/envdrop/envdrop_speaker_agent.hpp"
#include "vln/agents/workspace.hpp"
#include "vln/core/error.hpp"
#include "vln/core/hash.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/core/progress.hpp"
#include "vln/eval/bleu.hpp"
#include "vln/train/batcher.hpp"
#include "vln/train/checkpoint.hpp"
#include "vln/train/provenance.hpp"
#include "vln/train/recipe_changes.hpp"
#include "vln/train/run_lock.hpp"
#include "vln/train/run_log.hpp"
#include "vln/train/selection.hpp"
#include "vln/train/speaker_run.hpp"

namespace vln::train {
namespace {

using agents::Recipe;
using nlohmann::json;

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

// The first term (or the total) that is not finite, as "the loss <name> is <value>".
std::optional<std::string> non_finite_loss(const agents::StepLosses& losses) {
  auto check = [](const std::string& name, const torch::Tensor& t) -> std::optional<std::string> {
    const double v = t.item<double>();
    if (std::isfinite(v)) return std::nullopt;
    return "the loss" + (name.empty() ? std::string() : " " + name) + " is " + std::to_string(v);
  };
  if (auto bad = check("", losses.total)) return bad;
  for (const auto& [name, value] : losses.terms)
    if (auto bad = check(name, value)) return bad;
  return std::nullopt;
}

bool parameters_finite(agents::Agent& agent) {
  for (const auto& p : agent.parameters())
    if (!torch::isfinite(p).all().item<bool>()) return false;
  return true;
}

// An empty validation split would score 0/0; refuse it before training, naming the file.
std::vector<data::Episode> validation_episodes(const agents::Workspace& ws,
                                               const std::string& split) {
  auto episodes = ws.split_episodes(split);
  if (episodes.empty())
    throw DataError(ws.split_path(split), "", split,
                    "the validation split has no episodes (data.val_splits)");
  return episodes;
}

// val_unseen when validated, else the last split listed.
std::string selection_split_of(const Recipe& recipe) {
  std::string split = recipe.val_splits.empty() ? "" : recipe.val_splits.back();
  for (const auto& s : recipe.val_splits)
    if (s == "val_unseen") split = s;
  return split;
}

// The augmented episodes of data.augmentation (speaker-written: one instruction per path).
std::vector<data::Episode> augmentation_episodes(const Recipe& recipe) {
  auto episodes = data::expand_episodes(data::read_r2r(recipe.augmentation));
  if (episodes.empty())
    throw recipe_error(recipe, "data.augmentation",
                       recipe.augmentation + " has no instructions to train on");
  return episodes;
}

// One episode per path, without instruction: what a back-translating speaker describes.
std::vector<data::Episode> path_episodes(const std::vector<data::R2RPath>& paths) {
  std::vector<data::Episode> out;
  out.reserve(paths.size());
  for (const auto& p : paths) {
    data::Episode e;
    e.instr_id = std::to_string(p.path_id) + "_bt";
    e.path_id = p.path_id;
    e.scan = p.scan;
    e.path = p.path;
    e.heading = p.heading;
    out.push_back(std::move(e));
  }
  return out;
}

// back_translation.listener_run: the networks (not the optimisers) of that run's best
// checkpoint copied into `agent`, whose signature must match.
void initialise_from_listener(const Recipe& recipe, const std::string& run_dir,
                              agents::Agent& agent) {
  if (run_dir.empty()) return;
  LoadedRun listener = load_run(run_dir, "best");
  auto theirs = listener.agent->signature(), ours = agent.signature();
  theirs.erase("causal");  // the module may be added for back-translation
  ours.erase("causal");
  if (theirs != ours)
    throw recipe_error(recipe, "back_translation.listener_run",
                       run_dir + " does not match this listener (its signature " + theirs.dump() +
                           ", this run's " + ours.dump() + ")");
  torch::NoGradGuard no_grad;
  auto from = listener.agent->modules();
  for (const auto& to : agent.modules())
    for (const auto& source : from) {
      if (source.name != to.name) continue;
      auto params = source.module->named_parameters();
      for (auto& p : to.module->named_parameters()) p.value().copy_(params[p.key()]);
      auto buffers = source.module->named_buffers();
      for (auto& b : to.module->named_buffers()) b.value().copy_(buffers[b.key()]);
    }
}

// back_translation.speaker_run: EnvDrop's back-translation (digest 6.5) with that speaker run's
// best checkpoint, over the paths of data.augmentation. The loaded run must outlive the agent.
std::optional<LoadedRun> attach_back_translation(const Recipe& recipe, agents::Agent& agent) {
  const auto& keys = recipe.resolved.at("back_translation");
  const auto run_dir = keys.at("speaker_run").get<std::string>();
  if (run_dir.empty()) return std::nullopt;
  const std::string key = "back_translation.speaker_run";
  auto* listener = dynamic_cast<agents::EnvDropAgent*>(&agent);
  if (!listener)
    throw recipe_error(
        recipe, key,
        "back-translation trains agent.kind \"envdrop\", not \"" + recipe.agent_kind + "\"");
  if (recipe.augmentation.empty())
    throw recipe_error(recipe, "data.augmentation",
                       "back-translation draws its paths from data.augmentation (e.g. the "
                       "world's R2R_aug_paths.json)");
  if (recipe.pretrain_iters > 0)
    throw recipe_error(recipe, "train.pretrain_iters",
                       "back-translation mixes real and augmented batches itself: set 0");
  LoadedRun speaker = load_run(run_dir, "best");
  auto* writer = dynamic_cast<agents::EnvDropSpeakerAgent*>(speaker.agent.get());
  if (!writer)
    throw recipe_error(recipe, key, run_dir + " is not an agent.kind \"envdrop_speaker\" run");
  agents::BackTranslation bt;
  bt.speaker = writer;
  bt.paths = path_episodes(data::read_r2r(recipe.augmentation));
  bt.scope = agents::parse_env_drop_scope(recipe, "back_translation.mask_scope",
                                          keys.at("mask_scope").get<std::string>());
  bt.real_ml_weight = keys.at("real_ml_weight").get<double>();
  bt.augmented_ml_weight = keys.at("augmented_ml_weight").get<double>();
  listener->set_back_translation(std::move(bt));
  initialise_from_listener(recipe, keys.at("listener_run").get<std::string>(), agent);
  return std::optional<LoadedRun>(std::move(speaker));
}

// What run.json records of the augmentation file: its hash and, when vln_augment wrote it,
// the provenance it wrote beside it (the speaker run and checkpoint).
json augmentation_record(const Recipe& recipe, std::size_t episodes) {
  json out = {{"file", recipe.augmentation},
              {"xxh64", hash::to_hex(hash::file_hash(recipe.augmentation))},
              {"episodes", episodes},
              {"pretrain_iters", recipe.pretrain_iters}};
  const std::string provenance = recipe.augmentation + ".provenance.json";
  if (io::exists(provenance)) out["provenance"] = io::read_json(provenance);
  return out;
}

struct RunPaths {
  std::string dir, last, best, recipe, tokenizer;
};

// Checks the run directory fits the request (fresh or --resume) before anything is loaded.
std::vector<RecipeChange> check_run_dir(const RunPaths& paths, const Recipe& recipe,
                                        const TrainOptions& options) {
  if (!options.resume && io::exists(paths.last))
    throw DataError(paths.dir, "", "--out",
                    "already holds a trained run (checkpoints/last.pt); pass --resume to continue "
                    "it or choose another --out");
  if (!options.resume) return {};
  if (!io::exists(paths.last))
    throw DataError(paths.dir, "", "--resume", "no checkpoints/last.pt to resume from");
  return accepted_changes(io::read_json(paths.recipe), recipe.resolved, options.allow_change,
                          paths.recipe);
}

void write_run_files(const RunPaths& paths, const agents::Workspace& ws, agents::Agent& agent,
                     const TrainOptions& options, std::size_t augmented) {
  const Recipe& recipe = ws.recipe;
  io::write_file_atomic(paths.recipe, recipe.resolved.dump(2) + "\n");
  ws.tokenizer->save(paths.tokenizer);
  std::int64_t parameters = 0;
  for (const auto& p : agent.parameters()) parameters += p.numel();
  json run = {{"seed", recipe.seed},
              {"git_revision", git_revision()},
              {"build", build_info(recipe)},
              {"command_line", options.command_line},
              {"recipe_source", recipe.source},
              {"agent", agent.kind()},
              {"data_dir", ws.data_dir},
              {"connectivity_dir", ws.connectivity_dir},
              {"feature_file", ws.feature_file},
              {"signature", agent.signature()},
              {"train_episodes", ws.train_episodes.size()},
              {"parameters", parameters}};
  if (recipe.pretrain_iters > 0) run["augmentation"] = augmentation_record(recipe, augmented);
  io::write_file_atomic(paths.dir + "/run.json", run.dump(2) + "\n");
}

// One training run: the agent, its episode order, validators, the log and the checkpoints.
class Training {
 public:
  Training(const Recipe& recipe_in, const TrainOptions& options, RunPaths paths,
           std::vector<RecipeChange> changes)
      : options_(options),
        paths_(std::move(paths)),
        ws_(recipe_in, options.resume ? paths_.tokenizer : ""),
        recipe_(ws_.recipe),
        agent_(agents::make_agent(ws_, parse_device(recipe_in))),
        batcher_(ws_.train_episodes.size(), recipe_.seed),
        selection_split_(selection_split_of(recipe_)) {
    if (recipe_.pretrain_iters > 0) {  // one pool: train, then the augmented episodes
      pool_ = ws_.train_episodes;
      auto augmented = augmentation_episodes(recipe_);
      augmented_ = augmented.size();
      pool_.insert(pool_.end(), std::make_move_iterator(augmented.begin()),
                   std::make_move_iterator(augmented.end()));
      pool_batcher_.emplace(pool_.size(), recipe_.seed);
    }
    speaker_ = attach_back_translation(recipe_, *agent_);
    // Validation splits, loaded once (before anything is written: an empty one is refused).
    for (const auto& split : recipe_.val_splits)
      validators_.emplace_back(
          split, std::make_unique<eval::Evaluator>(*ws_.graphs, validation_episodes(ws_, split),
                                                   ws_.split_path(split)));
    if (options_.resume)
      restore(changes);
    else
      write_run_files(paths_, ws_, *agent_, options_, augmented_);
    log_.emplace(paths_.dir + "/log.jsonl", options_.resume, start_iter_);
    for (const auto& change : changes)
      log_->write({{"type", "recipe_change"},
                   {"iter", start_iter_},
                   {"key", change.key},
                   {"old", change.old_value},
                   {"new", change.new_value}});
  }

  TrainSummary run();

 private:
  void restore(const std::vector<RecipeChange>& changes);
  double learning_rate(std::int64_t iter) const;
  void train_iteration(std::int64_t iter, TrainSummary& summary, ProgressBar& bar);
  void validate(std::int64_t done);
  std::optional<ValidationScore> validate_routes(const std::string& split,
                                                 eval::Evaluator& evaluator, std::int64_t done);
  std::optional<ValidationScore> validate_instructions(const std::string& split,
                                                       eval::Evaluator& evaluator,
                                                       std::int64_t done);
  void save(const std::string& path, std::int64_t iteration);
  void check_parameters(std::int64_t iteration) {
    if (!parameters_finite(*agent_))
      throw divergence_error(recipe_, iteration, "the parameters are no longer finite", lr_,
                             last_checkpoint_);
  }

  const TrainOptions& options_;
  RunPaths paths_;
  agents::Workspace ws_;
  const Recipe& recipe_;
  std::unique_ptr<agents::Agent> agent_;
  std::optional<LoadedRun> speaker_;  ///< back-translation's speaker (agent_ points into it)
  EpisodeBatcher batcher_;
  std::vector<data::Episode> pool_;  ///< train + augmentation (train.pretrain_iters > 0)
  std::size_t augmented_ = 0;
  std::optional<EpisodeBatcher> pool_batcher_;
  std::string selection_split_;
  std::vector<std::pair<std::string, std::unique_ptr<eval::Evaluator>>> validators_;
  std::optional<JsonlLog> log_;
  std::int64_t start_iter_ = 0, last_checkpoint_ = -1;  // iteration in checkpoints/last.pt
  std::optional<ValidationScore> selected_, last_validation_;
  double lr_ = 0;
};

void Training::restore(const std::vector<RecipeChange>& changes) {
  auto state = load_checkpoint(paths_.last, agent_->signature(), agent_->modules(),
                               agent_->optimizers(), /*restore_rng=*/true);
  start_iter_ = last_checkpoint_ = state.iteration;
  if (!state.trainer.contains("batcher"))
    throw DataError(paths_.last, "checkpoint", "trainer.batcher",
                    "missing: cannot resume the episode order");
  batcher_.restore(state.trainer["batcher"]);
  if (pool_batcher_) {
    if (!state.trainer.contains("pool_batcher"))
      throw DataError(paths_.last, "checkpoint", "trainer.pool_batcher",
                      "missing: cannot resume the pre-training episode order");
    pool_batcher_->restore(state.trainer["pool_batcher"]);
  }
  selected_ = restore_selected(state.trainer, paths_.last);
  VLN_INFO("resuming " << paths_.dir << " at iteration " << start_iter_);
  if (!changes.empty()) record_changes(paths_.dir, recipe_, changes, start_iter_);
}

double Training::learning_rate(std::int64_t iter) const {
  if (recipe_.lr_schedule == "linear")
    return recipe_.lr * (1.0 - static_cast<double>(iter) / static_cast<double>(recipe_.iters));
  return recipe_.lr;
}

void Training::save(const std::string& path, std::int64_t iteration) {
  if (path == paths_.last) last_checkpoint_ = iteration;
  CheckpointState state;
  state.iteration = iteration;
  state.signature = agent_->signature();
  state.trainer = {{"batcher", batcher_.state()},
                   {"best_sr", selected_ ? selected_->success_rate : -1.0},
                   {"best_iteration", selected_ ? selected_->iteration : 0},
                   {"selected", selected_ ? selected_->to_json() : json(nullptr)},
                   {"selection_split", selection_split_}};
  if (pool_batcher_) state.trainer["pool_batcher"] = pool_batcher_->state();
  state.recipe = recipe_.resolved;
  save_checkpoint(path, agent_->modules(), agent_->optimizers(), state);
}

void Training::train_iteration(std::int64_t iter, TrainSummary& summary, ProgressBar& bar) {
  torch::manual_seed(iteration_seed(recipe_.seed, iter));
  lr_ = learning_rate(iter);
  for (const auto& named : agent_->optimizers())
    for (auto& group : named.optimizer->param_groups()) group.options().set_lr(lr_);

  const bool pretraining = iter < recipe_.pretrain_iters;
  std::vector<const data::Episode*> batch;
  const auto batch_size =
      static_cast<std::size_t>(recipe_.batch_size) *
      static_cast<std::size_t>(agent_->batches_per_step());  // EnvDrop `sample`: two batches
  if (pretraining)
    for (auto i : pool_batcher_->next(batch_size)) batch.push_back(&pool_[i]);
  else
    for (auto i : batcher_.next(batch_size)) batch.push_back(&ws_.train_episodes[i]);
  const bool diagnose = (iter + 1) % recipe_.causal_diagnostic_interval == 0;
  auto losses = agent_->train_step(batch, diagnose);
  if (auto bad = non_finite_loss(losses))
    throw divergence_error(recipe_, iter + 1, *bad, lr_, last_checkpoint_);
  for (const auto& named : agent_->optimizers()) named.optimizer->zero_grad();
  losses.total.backward();
  if (recipe_.grad_clip > 0)
    for (const auto& group : agent_->gradient_clip_groups())
      torch::nn::utils::clip_grad_norm_(group, recipe_.grad_clip);
  try {
    for (const auto& named : agent_->optimizers()) named.optimizer->step();
  } catch (const c10::Error& e) {  // e.g. a step size beyond the float range
    throw divergence_error(recipe_, iter + 1,
                           std::string("the optimizer step failed: ") + e.what_without_backtrace(),
                           lr_, last_checkpoint_);
  }

  const double total = losses.total.item<double>();
  if (iter == start_iter_) summary.first_loss_total = total;
  summary.last_loss_total = total;
  json record = {{"type", "train"}, {"iter", iter + 1}, {"loss_total", total}};
  if (recipe_.pretrain_iters > 0) record["phase"] = pretraining ? "pretrain" : "finetune";
  json names = json::array();
  std::ostringstream status;
  status << std::fixed << std::setprecision(3) << "loss " << total;
  for (const auto& [name, value] : losses.terms) {
    names.push_back(name);
    record["loss_" + name] = value.item<double>();
    status << " " << name << " " << value.item<double>();
  }
  record["terms"] = names;
  for (const auto& [key, value] : losses.stats.items()) record[key] = value;
  record["lr"] = lr_;
  log_->write(record);
  bar.tick(1, status.str());
}

void Training::validate(std::int64_t done) {
  check_parameters(done);
  const bool speaker = agent_->produces() == agents::Produces::kInstructions;
  for (auto& [split, evaluator] : validators_) {
    auto score = speaker ? validate_instructions(split, *evaluator, done)
                         : validate_routes(split, *evaluator, done);
    if (!score) continue;
    last_validation_ = score;
    if (replaces_selected(*score, selected_)) {
      selected_ = score;
      save(paths_.best, done);
    }
  }
  save(paths_.last, done);
  write_training_curves(paths_.dir + "/log.jsonl", paths_.dir + "/curves.png");
}

// SR, SPL, NE ... of greedy decoding; the selection score on the selection split.
std::optional<ValidationScore> Training::validate_routes(const std::string& split,
                                                         eval::Evaluator& evaluator,
                                                         std::int64_t done) {
  auto results = decode_episodes(*agent_, evaluator.episodes(),
                                 static_cast<std::size_t>(recipe_.batch_size), nullptr);
  auto report = evaluator.evaluate(results, "validation " + split);
  json line = summary_json(report.summary);
  line["type"] = "val";
  line["iter"] = done;
  line["split"] = split;
  log_->write(line);
  VLN_INFO("iter " << done << " " << split << ": SR " << std::setprecision(3)
                   << report.summary.success_rate << " SPL " << report.summary.spl << " NE "
                   << report.summary.nav_error);
  if (split != selection_split_) return std::nullopt;
  return ValidationScore{done, report.summary.success_rate, report.summary.nav_error,
                         static_cast<std::int64_t>(results.size())};
}

// A speaker: one greedy instruction per path, corpus BLEU against the path's references.
std::optional<ValidationScore> Training::validate_instructions(const std::string& split,
                                                               eval::Evaluator& evaluator,
                                                               std::int64_t done) {
  const auto routes = one_episode_per_path(evaluator.episodes());
  const auto generated =
      describe_episodes(*agent_, routes, static_cast<std::size_t>(recipe_.batch_size), {}, nullptr);
  const auto score = eval::score_instructions(evaluator.episodes(), generated,
                                              "validation " + split, ws_.split_path(split));
  log_->write({{"type", "val"},
               {"iter", done},
               {"split", split},
               {"bleu", 100 * score.bleu.bleu},
               {"unpenalized_bleu", 100 * score.bleu.unpenalized_bleu},
               {"paths", score.paths_scored},
               {"paths_skipped", score.paths_skipped}});
  VLN_INFO("iter " << done << " " << split << ": BLEU " << std::setprecision(3)
                   << 100 * score.bleu.bleu << " (unpenalized " << 100 * score.bleu.unpenalized_bleu
                   << ")");
  if (split != selection_split_) return std::nullopt;
  ValidationScore out;
  out.iteration = done;
  out.bleu = 100 * score.bleu.bleu;
  out.episodes = score.paths_scored;
  return out;
}

TrainSummary Training::run() {
  auto started = std::chrono::steady_clock::now();
  TrainSummary summary;
  const std::int64_t end_iter = options_.stop_after >= 0
                                    ? std::min<std::int64_t>(options_.stop_after, recipe_.iters)
                                    : recipe_.iters;
  ProgressBar bar("train", recipe_.iters, "it", options_.progress);
  bar.start_at(start_iter_);
  agent_->set_training(true);
  std::int64_t completed = start_iter_;
  for (std::int64_t iter = start_iter_; iter < end_iter; ++iter) {
    if (options_.stop_signal && options_.stop_signal->load() != 0) {
      summary.stopped_by_signal = options_.stop_signal->load();
      break;  // checked between iterations: the last one finished is checkpointed below
    }
    train_iteration(iter, summary, bar);
    const std::int64_t done = iter + 1;
    if (done % recipe_.val_interval == 0 || done == recipe_.iters) validate(done);
    completed = done;
  }
  // A run stopped early (--stop-after, a signal) checkpoints where it stopped, so --resume
  // continues there.
  if (completed > start_iter_ && completed < recipe_.iters && completed != last_checkpoint_) {
    check_parameters(completed);
    save(paths_.last, completed);
  }
  bar.finish();
  if (selected_ && last_validation_ && completed > start_iter_)
    log_->write(selection_record(selection_split_, *selected_, *last_validation_));
  summary.iterations = completed;
  summary.best_sr = selected_ && selected_->bleu < 0 ? selected_->success_rate : -1.0;
  summary.best_bleu = selected_ ? selected_->bleu : -1.0;
  summary.best_iteration = selected_ ? selected_->iteration : 0;
  if (last_validation_) {
    summary.last_validated_sr = last_validation_->success_rate;
    summary.last_validated_bleu = last_validation_->bleu;
    summary.last_validated_iteration = last_validation_->iteration;
  }
  summary.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  return summary;
}

}  // namespace

TrainSummary train_run(const Recipe& recipe, const TrainOptions& options) {
  VLN_CHECK(!options.run_dir.empty(), "no run dir");
  io::ensure_writable_dir(options.run_dir);
  io::ensure_writable_dir(options.run_dir + "/checkpoints");
  RunLock lock(options.run_dir);  // one trainer per run dir, held to the end
  RunPaths paths{options.run_dir, options.run_dir + "/checkpoints/last.pt",
                 options.run_dir + "/checkpoints/best_val_unseen.pt",
                 options.run_dir + "/recipe.json",
                 options.run_dir + "/" + agents::tokenizer_file_name(recipe.tokenizer_kind)};
  auto changes = check_run_dir(paths, recipe, options);
  configure_runtime(recipe.threads);
  Training training(recipe, options, std::move(paths), std::move(changes));
  return training.run();
}

}  // namespace vln::train
