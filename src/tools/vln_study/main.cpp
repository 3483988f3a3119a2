// vln_study: a with/without comparison as one command (docs/study.md). Exit codes: 0 done, 1 a
// cell failed or an internal error, 2 a bad plan or arguments.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <iostream>
#include <thread>

#include "common/cli_main.hpp"
#include "vln/core/log.hpp"
#include "vln/study/report.hpp"
#include "vln/study/runner.hpp"

namespace {

using namespace vln::study;

std::string default_dir(const std::string& dir, const Plan& plan) {
  return dir.empty() ? "studies/" + plan.name : dir;
}

// The study as its cells see it: the plan copied into the study directory.
Study prepared(const std::string& plan_path, const std::string& dir_option, bool replan) {
  const Plan given = load_plan(plan_path);
  const std::string dir = default_dir(dir_option, given);
  prepare_study(given, dir, replan);
  return Study(load_plan(dir + "/plan.json"), dir);
}

Study existing(const std::string& dir) {
  return Study(load_plan(dir + "/plan.json"), dir);
}

int print_commands(const Study& study, int stage) {
  const Environment env = current_environment(study.plan());
  for (const auto& cell : study.cells())
    if (stage == 0 || cell.stage == stage)
      std::cout << shell_line(study.cell_command(cell, env)) << "\n";
  return 0;
}

int print_status(const Study& study) {
  const Environment env = current_environment(study.plan());
  static const char* words[] = {"done", "resume", "redo", "new"};
  for (const auto& cell : study.cells()) {
    const auto s = study.status(cell, env);
    std::cout << cell.id << "\tstage " << cell.stage << "\t" << words[s.state] << "\t" << s.why
              << "\n";
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "Compare agents with and without the Causal Understanding Module as one command: a plan "
      "(arms = recipe + overrides, seeds, world, splits, decodings; docs/study.md) trained and "
      "decoded as a grid of cells, resumable, and reported with bootstrap intervals."};
  app.require_subcommand(1);
  std::string plan_path, dir, cell_id, log_level = "info";
  int jobs = 0, stage = 0, resamples = 2000;
  bool replan = false, no_progress = false;
  app.add_option("--log-level", log_level, "debug|info|warn|error|off");

  auto* run = app.add_subcommand("run", "Train and decode every cell not yet done");
  run->add_option("plan", plan_path, "The plan (JSON)")->required();
  run->add_option("--study", dir, "The study directory (default studies/<plan name>)");
  run->add_option("--jobs", jobs, "Cells at a time (default: cores / the plan's threads)")
      ->check(CLI::Range(1, 256));
  run->add_flag("--replan", replan,
                "Accept a plan that differs from the one the study directory holds (recorded "
                "with the date in plan_history.jsonl)");
  run->add_flag("--no-progress", no_progress, "No progress bar");

  auto* commands = app.add_subcommand(
      "commands", "Print one self-contained command per cell (for SLURM, GNU parallel, ...)");
  commands->add_option("plan", plan_path, "The plan (JSON)")->required();
  commands->add_option("--study", dir, "The study directory (default studies/<plan name>)");
  commands
      ->add_option("--stage", stage,
                   "Only the cells of this stage (1: trainings that need no other run, 2: "
                   "what needs stage 1, ...; 0: all, in an order that respects them)")
      ->check(CLI::Range(0, 100));
  commands->add_flag("--replan", replan, "As for run");

  auto* cell = app.add_subcommand("cell", "Do one cell (what `commands` prints)");
  cell->add_option("plan", plan_path, "The study's plan (<study>/plan.json)")->required();
  cell->add_option("--study", dir, "The study directory")->required();
  cell->add_option("--cell", cell_id, "The cell, e.g. train/follower/s1")->required();

  auto* report = app.add_subcommand("report", "Write <study>/report/ from what the study holds");
  report->add_option("study", dir, "The study directory")->required();
  report->add_option("--resamples", resamples, "Bootstrap resamples")
      ->check(CLI::Range(100, 1000000));

  auto* status = app.add_subcommand("status", "Each cell's state: done, resume, redo or new");
  status->add_option("study", dir, "The study directory")->required();

  app.footer(
      "Exit codes: 0 done; 1 a cell failed (its log is named) or an internal error; 2 a "
      "bad plan, recipe or argument (the message names the file and key).");
  return vln::tools::parse_and_run(app, argc, argv, "vln_study", [&]() -> int {
    vln::log::set_level(vln::log::parse_level(log_level, "--log-level"));
    if (*run) {
      const Study study = prepared(plan_path, dir, replan);
      RunOptions options;
      const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
      options.jobs = jobs > 0 ? jobs : std::max(1, cores / study.plan().threads);
      options.progress = !no_progress;
      return run_study(study, current_environment(study.plan()), options);
    }
    if (*commands) return print_commands(prepared(plan_path, dir, replan), stage);
    if (*cell) {
      const Study study(load_plan(plan_path), dir);
      return run_cell(study, study.cell(cell_id), current_environment(study.plan()));
    }
    if (*status) return print_status(existing(dir));
    ReportOptions options;
    options.bootstrap.resamples = resamples;
    std::cout << "wrote " << write_report(existing(dir), options) << "\n";
    return 0;
  });
}
