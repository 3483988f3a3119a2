// A study plan (docs/study.md): the arms to compare (a recipe with --set overrides each), the
// seeds every arm trains with, the world, the splits that select and that are reported, and the
// decodings of every trained run. vln_study expands it into cells (grid.hpp) and runs them.
#pragma once

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

namespace vln::study {

struct Arm {
  std::string name;    ///< names its runs: <study>/runs/<name>/s<seed>
  std::string recipe;  ///< a recipe file (relative to the directory vln_study runs in)
  /// --set overrides in the plan's order; a string value may hold "{run:ARM}", the run
  /// directory of ARM for the same seed (a dependency: ARM trains first).
  std::vector<std::pair<std::string, nlohmann::json>> set;
  std::vector<std::int64_t> seeds;  ///< empty: the plan's seeds
};

/// How every run of some arms is decoded and scored (vln_eval --run).
struct Decoding {
  std::string name = "greedy";    ///< names its outputs
  std::string decode = "greedy";  ///< greedy | beam | beam_submit | state_factored | pragmatic
  int beam = 0;                   ///< --beam K (0: vln_eval's default)
  std::vector<std::string> arms;  ///< the arms decoded; empty: every arm (greedy only)
  /// pragmatic: each decoded (listener) arm's speaker arm, whose run of the same seed rescores
  std::map<std::string, std::string> speakers;
  std::string search = "state_factored", lambda_split = "val_seen";  ///< pragmatic
};

/// A paired comparison: `with` minus `without`, seed by seed (both arms need the same seeds).
struct Comparison {
  std::string without, with;
};

struct Plan {
  std::string source;  ///< the plan file
  std::string text;    ///< its text, verbatim (the report shows it)
  std::string name;
  std::string world;     ///< the dataset directory every arm trains and is scored on
  std::string protocol;  ///< optional: a Markdown file the report shows verbatim
  std::vector<std::int64_t> seeds;
  int threads = 1;  ///< train.threads of every run (and one core per run)
  std::string selection_split = "val_unseen";  ///< where checkpoints are selected (the trainer's)
  std::vector<std::string> report_splits = {"val_seen", "val_unseen", "test"};
  std::vector<std::string> checkpoints = {"best", "last"};  ///< decoded and reported
  std::vector<Arm> arms;
  std::vector<Decoding> decodings;  ///< default: greedy for every arm
  std::vector<Comparison> comparisons;

  const Arm& arm(const std::string& name) const;
  /// The arm's seeds (its own, else the plan's).
  const std::vector<std::int64_t>& seeds_of(const Arm& arm) const;
  /// Whether `decoding` decodes `arm`.
  bool decodes(const Decoding& decoding, const std::string& arm) const;
};

/// Reads and checks a plan: unknown keys, wrong types, duplicate or malformed names, references
/// to arms that do not exist, dependency cycles, comparisons of arms with other seeds, splits
/// and checkpoints vln_eval does not know -> DataError naming the file, the entry and the key.
Plan parse_plan(const std::string& text, const std::string& source);
Plan load_plan(const std::string& path);

/// The arms whose runs `arm`'s overrides name ("{run:ARM}"), in order of appearance.
std::vector<std::string> run_references(const Arm& arm);

}  // namespace vln::study
