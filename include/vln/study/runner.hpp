// Running a study: one cell (`vln_study cell`, what `vln_study commands` prints), or the whole
// grid N cells at a time with progress (`vln_study run`), resumable after any interruption.
#pragma once

#include <string>

#include "vln/study/study.hpp"

namespace vln::study {

/// Does one cell unless it is done: a training cell moves a stale run aside (<study>/stale/),
/// records what it is run against (study_cell.json) and trains or resumes; a decode cell writes
/// each of its outputs (vln_eval --json, atomically) that is not yet written against the same
/// checkpoints. Returns the exit code (0 done; the failing tool's code otherwise).
int run_cell(const Study& study, const Cell& cell, const Environment& env);

struct RunOptions {
  int jobs = 1;          ///< cells at a time
  bool progress = true;  ///< the grid's progress bar
};

/// Copies nothing: the study directory must hold the plan (prepare_study). Says for every cell
/// whether it is reused, resumed, redone (and why) or new, then runs what is not done, `jobs`
/// at a time, each in its own process (vln_study cell) writing <study>/logs/<cell>.log; a
/// cell's dependents wait for it, and a failed cell's are skipped. Returns 0 when every cell is
/// done, 1 when some failed (each named with its log).
int run_study(const Study& study, const Environment& env, const RunOptions& options);

/// Writes the plan into <study>/plan.json, or checks it is the plan already there: a different
/// plan -> DataError naming both unless `replan`, which records the change (date, old and new
/// text) in <study>/plan_history.jsonl and takes the new plan.
void prepare_study(const Plan& plan, const std::string& study_dir, bool replan);

}  // namespace vln::study
