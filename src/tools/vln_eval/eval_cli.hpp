// vln_eval's command line as a function, shared by its two executables:
//   vln_eval       scores results files and reference agents; links eval/sim/data/graph only,
//                  neither LibTorch nor OpenCV, so a scoring process starts in milliseconds
//   vln_eval_full  the same command line plus what needs the heavy libraries: --run (decode a
//                  trained run; LibTorch) and --draw (pictures; OpenCV). vln_eval starts it
//                  (execv, same arguments) from its own directory when either is asked for.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "vln/data/episode.hpp"
#include "vln/eval/bleu.hpp"
#include "vln/eval/metrics.hpp"
#include "vln/eval/results.hpp"

namespace vln::graph {
class NavGraphSet;
}

namespace vln::tools {

/// The executable vln_eval hands --run and --draw to, found beside vln_eval.
inline constexpr const char* kEvalFullName = "vln_eval_full";

/// The dataset a trained run was trained on (its recipe.json).
struct RunDataset {
  std::string data_dir, connectivity_dir;
  bool writes_instructions = false;  ///< a speaker's run: its instructions are scored by BLEU
};

/// --run: what to decode, and how (--decode greedy|beam|state_factored|pragmatic, --beam K;
/// pragmatic: the speaker run, the candidate search and how lambda is chosen).
struct RunRequest {
  std::string run_dir, checkpoint, ablate, data_dir, connectivity_dir;
  std::string decode = "greedy";
  int beam = 10;
  std::string split;  ///< the split decoded (pragmatic refuses to choose lambda on it)
  std::string speaker_run, search = "state_factored";
  std::optional<double> lambda;
  std::string lambda_split = "val_seen";
  bool select_on_reported_split = false, physical_traversal = false;
};

/// --run on a speaker run: its instructions for the split, written into the run, and their BLEU.
struct SpeakerScore {
  eval::InstructionScore score;
  std::string instructions_path, r2r_path, checkpoint_path;
  std::int64_t checkpoint_iteration = 0;
};

/// A trained run's decode of a split.
struct RunDecode {
  std::vector<eval::AgentResult> results;            ///< one per episode, in episode order
  std::shared_ptr<const graph::NavGraphSet> graphs;  ///< the graphs it decoded on
  std::string checkpoint_path;
  std::int64_t checkpoint_iteration = 0;
  /// Pragmatic decoding: what was chosen (lambda, sweep, runs), written beside the results as
  /// <results>.pragmatic.json; "" otherwise.
  std::string choice_json;
};

/// --draw: pictures of the first `count` scored episodes into `dir`.
struct DrawRequest {
  std::string dir;
  int count = 0;
};

/// What an executable adds to the scoring core; an empty function means "not in this binary".
struct EvalExtensions {
  std::function<RunDataset(const std::string& run_dir)> run_dataset;
  std::function<RunDecode(const RunRequest&, const std::vector<data::Episode>&)> decode;
  std::function<SpeakerScore(const RunRequest&)> describe;
  std::function<void(const DrawRequest&, const eval::Evaluator&, const eval::EvalReport&,
                     const std::vector<eval::AgentResult>&, const graph::NavGraphSet&)>
      draw;
  /// vln_eval: start vln_eval_full for what is missing here. vln_eval_full: say it is missing.
  bool hand_on_to_full = false;
};

/// Runs vln_eval with the given arguments. Returns the process exit code: 0 on success (and
/// for --help), 2 for usage errors and bad data (the message is printed to stderr), 1 for an
/// internal error. With hand_on_to_full, --run / --draw replace the process by vln_eval_full.
int run_vln_eval(int argc, char** argv, const EvalExtensions& extensions);

}  // namespace vln::tools
