#include "vln/train/trainer.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <iomanip>
#include <optional>
#include <sstream>
#include <tuple>
#include <utility>

#include "vln/agents/agent.hpp"
#include "vln/agents/decoding.hpp"
#include "vln/agents/registry.hpp"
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
#include "vln/train/run_dir.hpp"
#include "vln/train/run_lock.hpp"
#include "vln/train/run_log.hpp"
#include "vln/train/selection.hpp"

namespace vln::train {

using agents::decode_episodes;
using agents::describe_episodes;
using agents::one_episode_per_path;
namespace {

using nlohmann::json;
using recipe::Recipe;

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
// best checkpoint, over the paths of data.augmentation (the recipe checks have made sure the
// keys fit together). The loaded run must outlive the agent.
std::optional<LoadedRun> attach_back_translation(const Recipe& recipe, agents::Agent& agent) {
  const auto& keys = recipe.back_translation;
  if (!keys.enabled()) return std::nullopt;
  auto* listener = agent.back_translation_listener();
  VLN_CHECK(listener, "agent.kind " << agent.kind() << " passed check_recipe");
  LoadedRun speaker = load_run(keys.speaker_run, "best");
  auto* writer = speaker.agent->back_translation_speaker();
  if (!writer)
    throw recipe_error(recipe, "back_translation.speaker_run",
                       keys.speaker_run + " is an agent.kind \"" + speaker.agent->kind() +
                           "\" run, which does not write back-translated instructions");
  agents::BackTranslation bt;
  bt.speaker = writer;
  bt.paths = data::route_episodes(data::read_r2r(recipe.augmentation), "bt");
  bt.scope = keys.mask_scope;
  bt.real_ml_weight = keys.real_ml_weight;
  bt.augmented_ml_weight = keys.augmented_ml_weight;
  listener->set_back_translation(std::move(bt));
  initialise_from_listener(recipe, keys.listener_run, agent);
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

// How the ranks' gradients combine so that N ranks x B/N match 1 x B: every agent's loss is a
// mean over its batch (seq2seq and follower: per step over the active rows; the speaker: per
// word position over the non-PAD targets; EnvDrop: IL summed and divided by the batch size, A2C
// divided by the batch's transitions), so the gradients are averaged (docs/distributed.md).
Reduction batch_reduction(const agents::Agent&) {
  return Reduction::kAverage;
}

// Rank r's torch seed for iteration `iter`: rank 0 draws what one process draws.
std::uint64_t rank_iteration_seed(std::uint64_t seed, std::int64_t iter, int rank) {
  return (iteration_seed(seed, iter) ^
          (static_cast<std::uint64_t>(rank) * 0x9E3779B97F4A7C15ULL)) >>
         1;
}

struct RunPaths {
  std::string dir, last, best, recipe, tokenizer;
  std::string best_loss;  ///< speakers: the lowest validation NLL's checkpoint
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
  json run = run_origin(ws, agent, options.command_line);
  run["train_episodes"] = ws.train_episodes.size();
  if (recipe.pretrain_iters > 0) run["augmentation"] = augmentation_record(recipe, augmented);
  io::write_file_atomic(paths.dir + "/run.json", run.dump(2) + "\n");
}

// One training run: the agent, its episode order, validators, the log and the checkpoints.
class Training {
 public:
  Training(const Recipe& recipe_in, const TrainOptions& options, RunPaths paths,
           std::vector<RecipeChange> changes, ProcessGroup* group)
      : options_(options),
        group_(group),
        lead_(group == nullptr || group->rank() == 0),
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
    else if (lead_)
      write_run_files(paths_, ws_, *agent_, options_, augmented_);
    if (group_) synchronise_start();
    if (!lead_) return;  // rank 0 logs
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
  void synchronise_start();
  std::vector<const data::Episode*> draw_batch(std::int64_t iter);
  std::vector<double> step_losses(std::int64_t iter, const agents::StepLosses& losses);
  void log_iteration(std::int64_t iter, const agents::StepLosses& losses,
                     const std::vector<double>& values, ProgressBar& bar);
  bool stop_requested() const { return options_.stop_signal && options_.stop_signal->load() != 0; }
  double learning_rate(std::int64_t iter) const;
  void train_iteration(std::int64_t iter, TrainSummary& summary, ProgressBar& bar);
  void validate(std::int64_t done);
  std::optional<ValidationScore> validate_routes(const std::string& split,
                                                 eval::Evaluator& evaluator, std::int64_t done);
  std::optional<ValidationScore> validate_instructions(const std::string& split,
                                                       eval::Evaluator& evaluator,
                                                       std::int64_t done);
  std::optional<double> validation_nll(const std::vector<data::Episode>& episodes);
  void save(const std::string& path, std::int64_t iteration);
  void check_parameters(std::int64_t iteration) {
    if (!parameters_finite(*agent_))
      throw divergence_error(recipe_, iteration, "the parameters are no longer finite", lr_,
                             last_checkpoint_);
  }

  const TrainOptions& options_;
  ProcessGroup* group_;      ///< null = one process
  bool lead_;                ///< rank 0 (or the only process): logs, validates, checkpoints
  bool peers_stop_ = false;  ///< a rank was signalled: every rank stops after this iteration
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
  std::optional<std::pair<std::int64_t, double>> best_loss_;  ///< speakers: (iteration, NLL)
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
  best_loss_ = restore_best_loss(state.trainer, paths_.last);
  VLN_INFO("resuming " << paths_.dir << " at iteration " << start_iter_);
  if (lead_ && !changes.empty()) record_changes(paths_.dir, recipe_, changes, start_iter_);
}

double Training::learning_rate(std::int64_t iter) const {
  if (recipe_.lr_schedule == recipe::LrSchedule::kLinear)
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
  if (best_loss_)
    state.trainer["best_loss"] = {{"iteration", best_loss_->first}, {"nll", best_loss_->second}};
  if (pool_batcher_) state.trainer["pool_batcher"] = pool_batcher_->state();
  state.recipe = recipe_.resolved;
  save_checkpoint(path, agent_->modules(), agent_->optimizers(), state);
}

// Every rank starts from rank 0's parameters and buffers (they are equal by the seed; this
// makes it so whatever the initialisation draws) and agrees on the iteration.
void Training::synchronise_start() {
  std::vector<torch::Tensor> state;
  for (const auto& named : agent_->modules()) {
    for (const auto& p : named.module->parameters()) state.push_back(p);
    for (const auto& b : named.module->buffers()) state.push_back(b);
  }
  group_->broadcast(state, "the start-up broadcast of the parameters");
  auto iteration = torch::full({1}, static_cast<double>(start_iter_), torch::kDouble);
  group_->broadcast({iteration}, "the start-up broadcast of the iteration");
  if (iteration.item<double>() != static_cast<double>(start_iter_))
    throw DataError(paths_.last, "checkpoint", "iteration",
                    "rank " + std::to_string(group_->rank()) + " resumes at iteration " +
                        std::to_string(start_iter_) + " but rank 0 at " +
                        std::to_string(static_cast<std::int64_t>(iteration.item<double>())) +
                        ": every rank must read the same checkpoints/last.pt");
}

// The iteration's episodes: batch_size x batches_per_step from the episode order (the same on
// every rank), of which a rank trains on its shard.
std::vector<const data::Episode*> Training::draw_batch(std::int64_t iter) {
  const bool pretraining = iter < recipe_.pretrain_iters;
  const auto batch_size = static_cast<std::size_t>(recipe_.batch_size);
  const int batches = agent_->batches_per_step();  // EnvDrop `sample`: two batches
  const auto total = batch_size * static_cast<std::size_t>(batches);
  std::vector<const data::Episode*> batch;
  if (pretraining)
    for (auto i : pool_batcher_->next(total)) batch.push_back(&pool_[i]);
  else
    for (auto i : batcher_.next(total)) batch.push_back(&ws_.train_episodes[i]);
  if (!group_) return batch;
  std::vector<const data::Episode*> shard;
  for (auto at : shard_positions(batch_size, batches, group_->rank(), group_->world_size()))
    shard.push_back(batch[at]);
  return shard;
}

// The total and each term as numbers; across ranks, combined as the gradients are (and the
// gradients all-reduced), so every rank logs and checks what one process of batch B would.
std::vector<double> Training::step_losses(std::int64_t iter, const agents::StepLosses& losses) {
  std::vector<double> values = {losses.total.item<double>()};
  for (const auto& term : losses.terms) values.push_back(term.second.item<double>());
  if (!group_) return values;
  auto synced = synchronise_step(*group_, agent_->parameters(), values, stop_requested(),
                                 batch_reduction(*agent_), iter + 1);
  peers_stop_ = synced.stop;
  return synced.losses;
}

void Training::train_iteration(std::int64_t iter, TrainSummary& summary, ProgressBar& bar) {
  torch::manual_seed(rank_iteration_seed(recipe_.seed, iter, group_ ? group_->rank() : 0));
  lr_ = learning_rate(iter);
  for (const auto& named : agent_->optimizers())
    for (auto& group : named.optimizer->param_groups()) group.options().set_lr(lr_);

  const auto batch = draw_batch(iter);
  const bool diagnose = (iter + 1) % recipe_.causal_diagnostic_interval == 0;
  auto losses = agent_->train_step(batch, diagnose);
  if (!group_)
    if (auto bad = non_finite_loss(losses))
      throw divergence_error(recipe_, iter + 1, *bad, lr_, last_checkpoint_);
  for (const auto& named : agent_->optimizers()) named.optimizer->zero_grad();
  losses.total.backward();
  const auto values = step_losses(iter, losses);
  if (group_ && !std::isfinite(values[0]))  // the combined loss: every rank stops alike
    throw divergence_error(recipe_, iter + 1, "the loss is " + std::to_string(values[0]), lr_,
                           last_checkpoint_);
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
  if (iter == start_iter_) summary.first_loss_total = values[0];
  summary.last_loss_total = values[0];
  if (lead_) log_iteration(iter, losses, values, bar);
}

// log.jsonl's train record: the (combined) loss terms, rank 0's stats, the learning rate.
void Training::log_iteration(std::int64_t iter, const agents::StepLosses& losses,
                             const std::vector<double>& values, ProgressBar& bar) {
  json record = {{"type", "train"}, {"iter", iter + 1}, {"loss_total", values[0]}};
  if (recipe_.pretrain_iters > 0)
    record["phase"] = iter < recipe_.pretrain_iters ? "pretrain" : "finetune";
  json names = json::array();
  std::ostringstream status;
  status << std::fixed << std::setprecision(3) << "loss " << values[0];
  for (std::size_t i = 0; i < losses.terms.size(); ++i) {
    const auto& name = losses.terms[i].first;
    names.push_back(name);
    record["loss_" + name] = values[i + 1];
    status << " " << name << " " << values[i + 1];
  }
  record["terms"] = names;
  for (const auto& [key, value] : losses.stats.items()) record[key] = value;
  record["lr"] = lr_;
  if (group_) record["world_size"] = group_->world_size();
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
  json line = {{"type", "val"},
               {"iter", done},
               {"split", split},
               {"bleu", 100 * score.bleu.bleu},
               {"unpenalized_bleu", 100 * score.bleu.unpenalized_bleu},
               {"paths", score.paths_scored},
               {"paths_skipped", score.paths_skipped}};
  const std::optional<double> nll = validation_nll(evaluator.episodes());
  if (nll) line["nll"] = *nll;
  log_->write(line);
  if (nll && split == selection_split_ && (!best_loss_ || *nll < best_loss_->second)) {
    best_loss_ = std::make_pair(done, *nll);
    save(paths_.best_loss, done);
  }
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

// A speaker's teacher-forced NLL per target token over every instruction of the split.
std::optional<double> Training::validation_nll(const std::vector<data::Episode>& episodes) {
  agents::InstructionNll total;
  const auto chunk = static_cast<std::size_t>(recipe_.batch_size);
  for (std::size_t start = 0; start < episodes.size(); start += chunk) {
    std::vector<const data::Episode*> part;
    for (std::size_t i = start; i < std::min(episodes.size(), start + chunk); ++i)
      part.push_back(&episodes[i]);
    const auto batch = agent_->instruction_nll(part);
    if (!batch) return std::nullopt;
    total.sum += batch->sum;
    total.tokens += batch->tokens;
  }
  if (total.tokens == 0) return std::nullopt;
  return total.sum / static_cast<double>(total.tokens);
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
    // Checked between iterations: the last one finished is checkpointed below. Ranks agree
    // on it in the step's exchange (peers_stop_), so all stop after the same iteration.
    if (group_ ? peers_stop_ : stop_requested()) {
      summary.stopped_by_signal = stop_requested() ? options_.stop_signal->load() : SIGTERM;
      break;
    }
    train_iteration(iter, summary, bar);
    const std::int64_t done = iter + 1;
    if (lead_ && (done % recipe_.val_interval == 0 || done == recipe_.iters)) validate(done);
    completed = done;
  }
  // A run stopped early (--stop-after, a signal) checkpoints where it stopped, so --resume
  // continues there.
  if (lead_ && completed > start_iter_ && completed < recipe_.iters &&
      completed != last_checkpoint_) {
    check_parameters(completed);
    save(paths_.last, completed);
  }
  bar.finish();
  if (lead_ && selected_ && last_validation_ && completed > start_iter_) {
    json record = selection_record(selection_split_, *selected_, *last_validation_);
    if (best_loss_)
      record["best_loss"] = {{"iteration", best_loss_->first},
                             {"nll", best_loss_->second},
                             {"checkpoint", "checkpoints/best_val_unseen_loss.pt"}};
    log_->write(record);
  }
  summary.iterations = completed;
  summary.best_sr = selected_ && selected_->bleu < 0 ? selected_->success_rate : -1.0;
  summary.best_bleu = selected_ ? selected_->bleu : -1.0;
  if (best_loss_) std::tie(summary.best_nll_iteration, summary.best_nll) = *best_loss_;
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

namespace {

// A process group for options.distributed (null for one process); the batch must split.
std::unique_ptr<ProcessGroup> make_group(const Recipe& recipe, const TrainOptions& options) {
  if (!options.distributed) return nullptr;
  const int ranks = options.distributed->world_size;
  if (recipe.batch_size % ranks != 0)
    throw recipe_error(recipe, "train.batch_size",
                       "expected a multiple of the " + std::to_string(ranks) +
                           " ranks (WORLD_SIZE, --nproc), got " +
                           std::to_string(recipe.batch_size));
  return std::make_unique<ProcessGroup>(*options.distributed);
}

}  // namespace

TrainSummary train_run(const Recipe& recipe, const TrainOptions& options) {
  VLN_CHECK(!options.run_dir.empty(), "no run dir");
  agents::check_recipe(recipe);  // its agent's combinations, before any data is read
  // Before the run dir is touched: a rank 0 that refuses it then ends the others' rendezvous.
  auto group = make_group(recipe, options);
  RunPaths paths{options.run_dir,
                 options.run_dir + "/checkpoints/last.pt",
                 options.run_dir + "/checkpoints/best_val_unseen.pt",
                 options.run_dir + "/recipe.json",
                 options.run_dir + "/" + agents::tokenizer_file_name(recipe.tokenizer_kind),
                 options.run_dir + "/checkpoints/best_val_unseen_loss.pt"};
  std::optional<RunLock> lock;
  std::vector<RecipeChange> changes;
  if (!group || group->rank() == 0) {  // the other ranks only read the run dir (--resume)
    io::ensure_writable_dir(options.run_dir);
    io::ensure_writable_dir(options.run_dir + "/checkpoints");
    lock.emplace(options.run_dir);  // one trainer per run dir, held to the end
    changes = check_run_dir(paths, recipe, options);
  } else if (options.resume && !io::exists(paths.last)) {
    throw DataError(paths.dir, "", "--resume",
                    "no checkpoints/last.pt to resume from on rank " +
                        std::to_string(group->rank()) + " (every rank reads it)");
  }
  configure_runtime(recipe.threads);
  Training training(recipe, options, std::move(paths), std::move(changes), group.get());
  return training.run();
}

}  // namespace vln::train
