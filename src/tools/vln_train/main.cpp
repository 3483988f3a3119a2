// vln_train: train an agent (recipe key agent.kind), optionally with the Causal Understanding
// Module, from a recipe. See docs/recipes.md. Exit codes: 0 ok, 2 usage/data error, 1 internal
// error, 130 / 143 stopped by SIGINT / SIGTERM (after checkpointing the last finished iteration).
#include <signal.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <iostream>

#include "common/cli_main.hpp"
#include "launcher.hpp"
#include "vln/recipe/recipe.hpp"
#include "vln/core/error.hpp"
#include "vln/core/log.hpp"
#include "vln/train/distributed.hpp"
#include "vln/train/selection.hpp"
#include "vln/train/trainer.hpp"

namespace {
// Set by SIGINT / SIGTERM, read by the training loop between iterations. The handler does
// nothing else (a lock-free atomic store is async-signal-safe) and resets itself, so a second
// signal ends the process at once.
std::atomic<int> g_stop_signal{0};
static_assert(std::atomic<int>::is_always_lock_free);

extern "C" void request_stop(int signal) {
  g_stop_signal.store(signal);
}

void watch_stop_signals() {
  struct sigaction action {};
  action.sa_handler = request_stop;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESETHAND;
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}
// --nproc N: checked here once (not N times), then N ranks of this command.
int launch(int nproc, int dist_timeout, const vln::recipe::Recipe& recipe, int argc, char** argv) {
  if (std::getenv("WORLD_SIZE") != nullptr)
    throw vln::DataError("--nproc", "", "--nproc",
                         "WORLD_SIZE is already set (a rank started by torchrun or --nproc): pass "
                         "one of them, not both");
  if (recipe.batch_size % nproc != 0)
    throw vln::DataError(recipe.source, "", "train.batch_size",
                         "expected a multiple of --nproc " + std::to_string(nproc) + ", got " +
                             std::to_string(recipe.batch_size));
  return vln::tools::launch_ranks(nproc, dist_timeout, argc, argv);
}
}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "Train a VLN agent (agent.kind: seq2seq | follower | speaker | envdrop) from a recipe "
      "(docs/recipes.md)."};
  std::string recipe_path, data_dir, connectivity, out_dir, log_level = "info";
  std::vector<std::string> overrides;
  bool resume = false, no_progress = false, schema = false;
  std::int64_t stop_after = -1;
  int nproc = 1, dist_timeout = -1;
  app.add_option("--recipe", recipe_path, "Recipe JSON file (recipes/*.json)");
  app.add_option("--data", data_dir, "Dataset directory (overrides data.dir)");
  app.add_option("--connectivity", connectivity,
                 "Connectivity directory (overrides data.connectivity)");
  app.add_option("--out", out_dir, "Run directory (default runs/<recipe file name>)");
  app.add_flag("--resume", resume, "Continue the run in --out from checkpoints/last.pt");
  std::vector<std::string> allow_change;
  app.add_option("--allow-change", allow_change,
                 "With --resume: accept a changed value of this recipe key (repeatable, e.g. "
                 "--allow-change train.iters); any other changed key is refused. Recorded in "
                 "run.json (resume_changes) and log.jsonl; recipe.json gets the new value");
  app.add_option("--set", overrides, "Override a recipe key: --set train.iters=200 (repeatable)");
  app.add_option("--stop-after", stop_after,
                 "Stop after this many iterations (checkpointed, resumable), as if interrupted");
  app.add_option("--nproc", nproc,
                 "Data-parallel training with this many processes on this machine (Gloo over "
                 "127.0.0.1): each trains on train.batch_size / N episodes of every batch, the "
                 "gradients are all-reduced, rank 0 validates, logs and checkpoints. Across "
                 "machines start one vln_train per rank with torchrun's RANK, WORLD_SIZE, "
                 "MASTER_ADDR and MASTER_PORT set instead (docs/distributed.md)")
      ->check(CLI::Range(1, 1024));
  app.add_option("--dist-timeout", dist_timeout,
                 "Seconds a rank waits for the others in a collective before it fails (default "
                 "VLN_DIST_TIMEOUT or 1800; must exceed rank 0's validation time)")
      ->check(CLI::Range(1, 1 << 30));
  app.add_flag("--no-progress", no_progress, "No progress bar");
  app.add_flag("--schema", schema, "Print the recipe schema (Markdown) and exit");
  app.add_option("--log-level", log_level, "debug|info|warn|error|off");
  app.footer(
      "Exit codes: 0 trained; 2 bad recipe, data or arguments (the message names the file and "
      "key); 1 internal error; 130 (SIGINT) / 143 (SIGTERM): stopped after checkpointing the "
      "last finished iteration into checkpoints/last.pt, which --resume continues to the "
      "uninterrupted result; 3 data-parallel training failed (another rank exited, the network "
      "failed or --dist-timeout passed; the message names the rank and the operation).");
  return vln::tools::parse_and_run(app, argc, argv, "vln_train", [&]() -> int {
    vln::log::set_level(vln::log::parse_level(log_level, "--log-level"));
    if (schema) {
      std::cout << vln::recipe::recipe_schema_markdown();
      return 0;
    }
    if (recipe_path.empty())
      throw vln::DataError("--recipe", "", "--recipe", "a recipe file is required");
    if (!data_dir.empty())
      overrides.insert(overrides.begin(), "data.dir=" + nlohmann::json(data_dir).dump());
    if (!connectivity.empty())
      overrides.insert(overrides.begin(),
                       "data.connectivity=" + nlohmann::json(connectivity).dump());
    auto recipe = vln::recipe::load_recipe(recipe_path, overrides);
    if (nproc > 1) return launch(nproc, dist_timeout, recipe, argc, argv);
    vln::train::TrainOptions options;
    options.run_dir =
        out_dir.empty() ? "runs/" + std::filesystem::path(recipe_path).stem().string() : out_dir;
    options.resume = resume;
    if (!allow_change.empty() && !resume)
      throw vln::DataError("--allow-change", "", "--allow-change",
                           "only makes sense with --resume");
    options.allow_change = allow_change;
    options.progress = !no_progress;
    options.stop_after = stop_after;
    for (int i = 0; i < argc; ++i) options.command_line += (i ? " " : "") + std::string(argv[i]);
    options.distributed = vln::train::distributed_from_environment();
    if (options.distributed && dist_timeout > 0)
      options.distributed->timeout = std::chrono::seconds(dist_timeout);
    if (options.distributed && options.distributed->rank != 0) options.progress = false;
    watch_stop_signals();
    options.stop_signal = &g_stop_signal;
    vln::train::TrainSummary summary;
    try {
      summary = vln::train::train_run(recipe, options);
    } catch (const vln::train::DistributedError& e) {
      std::cerr << "vln_train: error: " << e.what() << "\n";
      return 3;
    }
    if (summary.stopped_by_signal != 0) {
      const bool sigint = summary.stopped_by_signal == SIGINT;
      std::cerr << "vln_train: stopped by " << (sigint ? "SIGINT" : "SIGTERM");
      if (std::filesystem::exists(options.run_dir + "/checkpoints/last.pt"))
        std::cerr << " after iteration " << summary.iterations
                  << "; checkpoints/last.pt holds it: continue with --resume --out "
                  << options.run_dir << "\n";
      else
        std::cerr << " before the first iteration finished; nothing was trained\n";
      return 128 + summary.stopped_by_signal;  // 130 for SIGINT, 143 for SIGTERM
    }
    if (options.distributed && options.distributed->rank != 0) return 0;  // rank 0 reports
    std::cout << "trained " << summary.iterations << " iterations in " << summary.seconds
              << " s; run dir " << options.run_dir << "\n";
    if (summary.best_sr >= 0)
      std::cout << "selected val SR " << summary.best_sr << " at iteration "
                << summary.best_iteration
                << " (checkpoints/best_val_unseen.pt; rule: " << vln::train::kSelectionRule << ")\n"
                << "last validated SR " << summary.last_validated_sr << " at iteration "
                << summary.last_validated_iteration << " (checkpoints/last.pt)\n";
    if (summary.best_bleu >= 0)
      std::cout << "selected val BLEU " << summary.best_bleu << " at iteration "
                << summary.best_iteration
                << " (checkpoints/best_val_unseen.pt; rule: " << vln::train::kSpeakerSelectionRule
                << ")\n"
                << "last validated BLEU " << summary.last_validated_bleu << " at iteration "
                << summary.last_validated_iteration << " (checkpoints/last.pt)\n";
    if (summary.best_nll >= 0)
      std::cout << "lowest val NLL " << summary.best_nll << " per token at iteration "
                << summary.best_nll_iteration << " (checkpoints/best_val_unseen_loss.pt)\n";
    return 0;
  });
}
