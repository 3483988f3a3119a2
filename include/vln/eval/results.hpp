// Results files (reference digest 2.5): a JSON list of
//   {"instr_id": "<path_id>_<k>", "trajectory": [[viewpoint_id, heading_rad, elevation_rad], ...]}
// whose first trajectory entry is the episode's start viewpoint.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "vln/data/trajectory.hpp"

namespace vln::eval {

using data::TrajectoryPoint;  // defined in data, so viz can draw trajectories without eval

struct AgentResult {
  std::string instr_id;
  std::vector<TrajectoryPoint> trajectory;
};

/// Parse a results file's text; `source` names it in errors. Malformed JSON -> DataError with
/// line and column; not a list, an entry that is not an object, a missing/ill-typed instr_id or
/// trajectory, an empty trajectory, or a point that is not [string, number, number] -> DataError
/// naming "entry N (instr_id X)" and the field (e.g. "trajectory[3][1]").
std::vector<AgentResult> parse_results(std::string_view text, const std::string& source);
std::vector<AgentResult> read_results(const std::string& path);
/// Serialise as Python's json.dump(results) does (", " and ": " separators, one line, Python
/// float repr), so files match those written by the reference codebases' write_results().
std::string write_results(const std::vector<AgentResult>& results);

/// Where a decode of a training run's checkpoint is written inside the run, named by checkpoint
/// so that one checkpoint's results are never taken for another's (vln_compare reads
/// results_<split>.json as the run's):
///   "best" / "" / checkpoints/best_val_unseen.pt   <run>/results_<split>.json
///   "last" / checkpoints/last.pt                   <run>/results_<split>_last.json
///   another file inside the run (e.g. it_900.pt)   <run>/results_<split>_checkpoint_it_900.json
/// each with _no_<input> when `ablate` names an input, then _<decoding> when `decoding` is not
/// empty (decoding_tag: results_val_unseen_beam10.json). A checkpoint outside the run has no
/// place there: nullopt.
std::optional<std::string> run_results_path(const std::string& run_dir, const std::string& split,
                                            const std::string& checkpoint,
                                            const std::string& ablate,
                                            const std::string& decoding = "");

/// The results-file tag of a decoding: "" for greedy (the run's own results), else the mode and
/// its beam size ("beam10", "state_factored40").
std::string decoding_tag(const std::string& mode, int beam_size);

}  // namespace vln::eval
