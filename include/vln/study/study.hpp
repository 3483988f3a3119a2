// A plan expanded over its study directory: the cells (a training run per arm and seed, a decode
// per run and decoding), where each writes, what each runs and how to tell whether a cell is
// done - the same for `vln_study run`, `vln_study commands` and `vln_study cell`.
//
// <study>/plan.json                           the plan, as given
// <study>/runs/<arm>/s<seed>/                 a vln_train run directory, plus study_cell.json
// <study>/runs/<arm>/s<seed>/study/           its decodes: <decoding>_<checkpoint>_<split>.json
//                                             (vln_eval --json) and <decoding>.cell.json
// <study>/logs/<cell>.log                     each cell's output
// <study>/stale/...                           runs moved aside because the plan, the world or
//                                             the commit changed (never deleted)
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "vln/recipe/recipe.hpp"
#include "vln/study/plan.hpp"

namespace vln::study {

enum class CellKind { kTrain, kDecode };

struct Cell {
  std::string id;  ///< "train/<arm>/s<seed>" | "decode/<arm>/s<seed>/<decoding>"
  CellKind kind = CellKind::kTrain;
  std::string arm;
  std::int64_t seed = 0;
  std::size_t decoding = 0;             ///< decode cells: index into Plan::decodings
  std::vector<std::size_t> depends_on;  ///< indices of the cells that must be done first
  int stage = 1;                        ///< 1 + the longest chain of cells before it
  std::int64_t weight = 1;              ///< progress units (training iterations)
};

/// One output of a decode cell.
struct DecodeOutput {
  std::string checkpoint, split, path;
};

/// What the cell's state is recorded against: the build and the world.
struct Environment {
  std::string bin_dir;            ///< where vln_train, vln_eval and vln_study are
  std::string commit;             ///< the checkout's HEAD (core's source_revision)
  std::string world_fingerprint;  ///< world_fingerprint(plan.world)
};

/// The state of a cell on disk, and why.
struct CellStatus {
  enum State { kDone, kResume, kRedo, kNew } state = kNew;
  std::string why;
};

class Study {
 public:
  /// The plan's recipes are loaded with each arm's overrides (a bad recipe or override ->
  /// DataError naming the arm).
  Study(Plan plan, std::string dir);

  const Plan& plan() const { return plan_; }
  const std::string& dir() const { return dir_; }
  const std::vector<Cell>& cells() const { return cells_; }
  /// The cell named `id`; another id -> DataError naming --cell.
  const Cell& cell(const std::string& id) const;

  std::string run_dir(const std::string& arm, std::int64_t seed) const;
  std::string log_path(const Cell& cell) const;
  /// The --set overrides of an arm's run for a seed: its own ("{run:ARM}" resolved), then the
  /// world (data.dir), the seed and the plan's threads.
  std::vector<std::string> overrides(const Arm& arm, std::int64_t seed) const;
  /// The arm's recipe with those overrides (what vln_train writes as recipe.json).
  recipe::Recipe recipe(const Arm& arm, std::int64_t seed) const;
  std::vector<DecodeOutput> decode_outputs(const Cell& cell) const;

  /// The command that does one cell: vln_study cell PLAN --study DIR --cell ID.
  std::vector<std::string> cell_command(const Cell& cell, const Environment& env) const;
  /// What the cell runs itself: vln_train for a training cell; one vln_eval per output
  /// (index into decode_outputs) for a decode cell.
  std::vector<std::string> train_command(const Cell& cell, const Environment& env,
                                         bool resume) const;
  std::vector<std::string> eval_command(const Cell& cell, const DecodeOutput& output,
                                        const Environment& env) const;

  /// What a cell's record must say for it to be reused.
  nlohmann::json expected_record(const Cell& cell, const Environment& env) const;
  std::string record_path(const Cell& cell) const;
  CellStatus status(const Cell& cell, const Environment& env) const;

 private:
  void add_cells();

  Plan plan_;
  std::string dir_, plan_path_;
  std::vector<Cell> cells_;
};

/// The environment of this process: its executable's directory, the commit, the world's
/// fingerprint.
Environment current_environment(const Plan& plan);

/// A content hash over a dataset directory's files (scans.txt, R2R_*.json, world.json,
/// connectivity/*.json, features/*.tsv): two worlds with equal fingerprints are the same data.
std::string world_fingerprint(const std::string& dir);

/// argv as one shell-quoted line (`vln_study commands`, the logs).
std::string shell_line(const std::vector<std::string>& argv);

/// Whether a run's log.jsonl holds the closing selection record of iteration `iters`.
bool training_finished(const std::string& run_dir, std::int64_t iters);

}  // namespace vln::study
