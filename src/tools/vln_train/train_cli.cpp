#include "train_cli.hpp"

#include <signal.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <sstream>

#include "common/cli_main.hpp"
#include "launcher.hpp"
#include "vln/agents/registry.hpp"
#include "vln/core/error.hpp"
#include "vln/core/log.hpp"
#include "vln/recipe/recipe.hpp"
#include "vln/train/distributed.hpp"
#include "vln/train/selection.hpp"
#include "vln/train/trainer.hpp"

namespace vln::tools {
namespace {

// Set by SIGINT / SIGTERM, read by the training loop between iterations. The handler does
// nothing else (a lock-free atomic store is async-signal-safe) and resets itself, so a second
// signal ends the process at once.
std::atomic<int> g_stop_signal{0};
static_assert(std::atomic<int>::is_always_lock_free);

extern "C" void request_stop(int signal) {
  g_stop_signal.store(signal);
}

// Watches SIGINT and SIGTERM while it lives; puts the previous handlers back.
class StopSignals {
 public:
  StopSignals() {
    g_stop_signal.store(0);
    struct sigaction action {};
    action.sa_handler = request_stop;
    sigemptyset(&action.sa_mask);
    action.sa_flags = SA_RESETHAND;
    sigaction(SIGINT, &action, &previous_int_);
    sigaction(SIGTERM, &action, &previous_term_);
  }
  ~StopSignals() {
    sigaction(SIGINT, &previous_int_, nullptr);
    sigaction(SIGTERM, &previous_term_, nullptr);
  }
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;

 private:
  struct sigaction previous_int_ {
  }, previous_term_{};
};

struct Arguments {
  std::string recipe_path, data_dir, connectivity, out_dir, log_level = "info";
  std::vector<std::string> overrides, allow_change;
  bool resume = false, no_progress = false, schema = false;
  std::int64_t stop_after = -1;
  int nproc = 1, dist_timeout = -1;
};

std::string registered_kinds() {
  std::string names;
  for (const auto& kind : agents::agent_kinds()) names += (names.empty() ? "" : " | ") + kind.name;
  return names;
}

void add_options(CLI::App& app, Arguments& a) {
  app.add_option("--recipe", a.recipe_path, "Recipe JSON file (recipes/*.json)");
  app.add_option("--data", a.data_dir, "Dataset directory (overrides data.dir)");
  app.add_option("--connectivity", a.connectivity,
                 "Connectivity directory (overrides data.connectivity)");
  app.add_option("--out", a.out_dir, "Run directory (default runs/<recipe file name>)");
  app.add_flag("--resume", a.resume, "Continue the run in --out from checkpoints/last.pt");
  app.add_option("--allow-change", a.allow_change,
                 "With --resume: accept a changed value of this recipe key (repeatable, e.g. "
                 "--allow-change train.iters); any other changed key is refused. Recorded in "
                 "run.json (resume_changes) and log.jsonl; recipe.json gets the new value");
  app.add_option("--set", a.overrides, "Override a recipe key: --set train.iters=200 (repeatable)");
  app.add_option("--stop-after", a.stop_after,
                 "Stop after this many iterations (checkpointed, resumable), as if interrupted");
  app.add_option("--nproc", a.nproc,
                 "Data-parallel training with this many processes on this machine (Gloo over "
                 "127.0.0.1): each trains on train.batch_size / N episodes of every batch, the "
                 "gradients are all-reduced, rank 0 validates, logs and checkpoints. Across "
                 "machines start one vln_train per rank with torchrun's RANK, WORLD_SIZE, "
                 "MASTER_ADDR and MASTER_PORT set instead (docs/distributed.md)")
      ->check(CLI::Range(1, 1024));
  app.add_option("--dist-timeout", a.dist_timeout,
                 "Seconds a rank waits for the others in a collective before it fails (default "
                 "VLN_DIST_TIMEOUT or 1800; must exceed rank 0's validation time)")
      ->check(CLI::Range(1, 1 << 30));
  app.add_flag("--no-progress", a.no_progress, "No progress bar");
  app.add_flag("--schema", a.schema,
               "Print the recipe schema and the registered agent kinds (Markdown) and exit");
  app.add_option("--log-level", a.log_level, "debug|info|warn|error|off");
  app.footer(
      "Exit codes: 0 trained; 2 bad recipe, data or arguments (the message names the file and "
      "key); 1 internal error; 130 (SIGINT) / 143 (SIGTERM): stopped after checkpointing the "
      "last finished iteration into checkpoints/last.pt, which --resume continues to the "
      "uninterrupted result; 3 data-parallel training failed (another rank exited, the network "
      "failed or --dist-timeout passed; the message names the rank and the operation).");
}

// --nproc N: checked here once (not N times), then N ranks of this command.
int launch(const Arguments& a, const recipe::Recipe& recipe, int argc, char** argv) {
  if (std::getenv("WORLD_SIZE") != nullptr)
    throw DataError("--nproc", "", "--nproc",
                    "WORLD_SIZE is already set (a rank started by torchrun or --nproc): pass "
                    "one of them, not both");
  if (recipe.batch_size % a.nproc != 0)
    throw DataError(recipe.source, "", "train.batch_size",
                    "expected a multiple of --nproc " + std::to_string(a.nproc) + ", got " +
                        std::to_string(recipe.batch_size));
  return launch_ranks(a.nproc, a.dist_timeout, argc, argv);
}

train::TrainOptions train_options(const Arguments& a, int argc, char** argv) {
  train::TrainOptions options;
  options.run_dir = a.out_dir.empty()
                        ? "runs/" + std::filesystem::path(a.recipe_path).stem().string()
                        : a.out_dir;
  options.resume = a.resume;
  if (!a.allow_change.empty() && !a.resume)
    throw DataError("--allow-change", "", "--allow-change", "only makes sense with --resume");
  options.allow_change = a.allow_change;
  options.progress = !a.no_progress;
  options.stop_after = a.stop_after;
  for (int i = 0; i < argc; ++i) options.command_line += (i ? " " : "") + std::string(argv[i]);
  options.distributed = train::distributed_from_environment();
  if (options.distributed && a.dist_timeout > 0)
    options.distributed->timeout = std::chrono::seconds(a.dist_timeout);
  if (options.distributed && options.distributed->rank != 0) options.progress = false;
  return options;
}

// One write per message: the ranks of a data-parallel run share stderr.
int report_stop(const train::TrainSummary& summary, const std::string& run_dir) {
  std::ostringstream message;
  message << "vln_train: stopped by "
          << (summary.stopped_by_signal == SIGINT ? "SIGINT" : "SIGTERM");
  if (std::filesystem::exists(run_dir + "/checkpoints/last.pt"))
    message << " after iteration " << summary.iterations
            << "; checkpoints/last.pt holds it: continue with --resume --out " << run_dir << "\n";
  else
    message << " before the first iteration finished; nothing was trained\n";
  std::cerr << message.str() << std::flush;
  return 128 + summary.stopped_by_signal;  // 130 for SIGINT, 143 for SIGTERM
}

void report(const train::TrainSummary& summary, const std::string& run_dir) {
  std::cout << "trained " << summary.iterations << " iterations in " << summary.seconds
            << " s; run dir " << run_dir << "\n";
  const auto selected = [&](const char* what, double value, const char* rule) {
    std::cout << "selected val " << what << " " << value << " at iteration "
              << summary.best_iteration << " (checkpoints/best_val_unseen.pt; rule: " << rule
              << ")\n";
  };
  const auto last = [&](const char* what, double value) {
    std::cout << "last validated " << what << " " << value << " at iteration "
              << summary.last_validated_iteration << " (checkpoints/last.pt)\n";
  };
  if (summary.best_sr >= 0) {
    selected("SR", summary.best_sr, train::kSelectionRule);
    last("SR", summary.last_validated_sr);
  }
  if (summary.best_bleu >= 0) {
    selected("BLEU", summary.best_bleu, train::kSpeakerSelectionRule);
    last("BLEU", summary.last_validated_bleu);
  }
  if (summary.best_nll >= 0)
    std::cout << "lowest val NLL " << summary.best_nll << " per token at iteration "
              << summary.best_nll_iteration << " (checkpoints/best_val_unseen_loss.pt)\n";
}

int train(Arguments& a, int argc, char** argv) {
  log::set_level(log::parse_level(a.log_level, "--log-level"));
  if (a.schema) {
    std::cout << recipe::recipe_schema_markdown() << "\n" << agents::agent_kinds_markdown();
    return 0;
  }
  if (a.recipe_path.empty())
    throw DataError("--recipe", "", "--recipe", "a recipe file is required");
  if (!a.data_dir.empty())
    a.overrides.insert(a.overrides.begin(), "data.dir=" + nlohmann::json(a.data_dir).dump());
  if (!a.connectivity.empty())
    a.overrides.insert(a.overrides.begin(),
                       "data.connectivity=" + nlohmann::json(a.connectivity).dump());
  const auto recipe = recipe::load_recipe(a.recipe_path, a.overrides);
  if (a.nproc > 1) return launch(a, recipe, argc, argv);
  auto options = train_options(a, argc, argv);
  StopSignals watching;
  options.stop_signal = &g_stop_signal;
  train::TrainSummary summary;
  try {
    summary = train::train_run(recipe, options);
  } catch (const train::DistributedError& e) {
    std::cerr << "vln_train: error: " << e.what() << "\n";
    return 3;
  }
  if (summary.stopped_by_signal != 0) return report_stop(summary, options.run_dir);
  if (options.distributed && options.distributed->rank != 0) return 0;  // rank 0 reports
  report(summary, options.run_dir);
  return 0;
}

}  // namespace

int run_vln_train(int argc, char** argv) {
  CLI::App app{"Train a VLN agent (agent.kind: " + registered_kinds() +
               ") from a recipe (docs/recipes.md)."};
  Arguments arguments;
  add_options(app, arguments);
  return parse_and_run(app, argc, argv, "vln_train", [&] { return train(arguments, argc, argv); });
}

}  // namespace vln::tools
