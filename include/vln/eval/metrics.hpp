// R2R evaluation, exactly as the official scripts compute it (reference digest section 3):
//   d(a, b)  shortest-path distance over the navigation graph, Dijkstra from a (as the Python
//            code indexes distances[a][b]); edge weight = R2R utils.distance, bit for bit
//   NE       d(final, goal)                       OSR  oracle error < 3 m (strict)
//   oracle   min over trajectory viewpoints (start included) of d(v, goal)
//   SR       NE < 3 m (strict)                    TL   sum of d(v_k, v_k+1) over entries
//   SPL      S * l / max(TL, l), l = d(start, goal) (the graph distance, not the JSON field)
//   steps    len(trajectory) - 1
//   nDTW     exp(-DTW(Q, R) / (|R| * 3)), Ilharco et al. 2019; R = reference path, Q = the
//            trajectory's viewpoints with consecutive repeats removed (turning in place is not
//            a new point), DTW cost d(q, r)
//   SDTW     SR * nDTW (strict success, as SR)
//   CLS      PC * LS, Jain et al. 2019 (google-research r4r cls.py): PC = mean over r in R of
//            exp(-min_q d(r, q) / 3), EPL = PC * PL(R), LS = EPL / (EPL + |EPL - PL(Q)|),
//            PL = sum of d over consecutive points
// Which episodes are scored (EvalOptions::instructions): by default the official rule of
// tasks/R2R/eval.py, instr_ids <path_id>_0..2 (range(3)) of each path - other instructions
// (val_seen path 757 has a fourth) are left out of every metric; InstructionRule::kAll scores them
// all. Aggregates are means over episodes computed as numpy does (pairwise summation), so they
// match np.average bit for bit. Degenerate cases the Python code divides by zero on: SPL = S when
// l = TL = 0; LS = 1 when EPL = PL(Q) = 0.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include "vln/data/episode.hpp"
#include "vln/eval/results.hpp"

namespace vln::graph {
class ScanGraph;
class NavGraphSet;
struct Position;
}  // namespace vln::graph

namespace vln::eval {

using data::kSuccessDistance;  ///< 3 m; success is d < 3 (strict); defined in data/trajectory.hpp

/// The distances the metrics use: rows of the scan graph's lazily computed single-source
/// Dijkstra (graph::ScanGraph::distances_from), so only the sources the metrics need (goals,
/// starts, trajectory points) are ever computed - never all pairs.
class ScanDistances {
 public:
  explicit ScanDistances(const graph::ScanGraph& graph);

  /// Metres from `source` to every panorama index; +inf where unreachable.
  const std::vector<double>& from(std::uint32_t source) const;
  double operator()(std::uint32_t a, std::uint32_t b) const { return from(a)[b]; }
  const graph::ScanGraph& graph() const { return graph_; }
  /// Source rows the scan graph has computed so far.
  std::size_t sources_computed() const;

 private:
  const graph::ScanGraph& graph_;
};

struct EpisodeScore {
  std::string instr_id;
  std::size_t episode_index = 0;  ///< index into Evaluator::episodes()
  std::string scan;
  double nav_error = 0;          ///< m
  double oracle_error = 0;       ///< m
  double trajectory_length = 0;  ///< m (TL)
  double shortest_length = 0;    ///< m, d(start, goal)
  int steps = 0;
  bool success = false;
  bool oracle_success = false;
  double spl = 0, ndtw = 0, sdtw = 0, cls = 0;
};

struct Summary {
  std::size_t episodes = 0;
  double nav_error = 0, oracle_error = 0, steps = 0, trajectory_length = 0;
  double success_rate = 0, oracle_rate = 0, spl = 0, ndtw = 0, sdtw = 0, cls = 0;
};

/// Which instructions of each path are scored.
enum class InstructionRule {
  kOfficial,  ///< <path_id>_0..2, as the official R2R eval.py (range(3)); others are ignored
  kAll,       ///< every instruction of the split (the convention of later code bases)
};
/// Instructions per path the official evaluation scores.
inline constexpr int kOfficialInstructionsPerPath = 3;
/// "official" or "all" (the value of the "instructions" key in the JSON report).
const char* instruction_rule_key(InstructionRule rule);
/// A phrase for reports: "instructions <path_id>_0..2 of each path (official eval.py)" or
/// "every instruction of the split".
const char* instruction_rule_text(InstructionRule rule);
/// Whether `rule` scores the episode.
bool is_scored(const data::Episode& episode, InstructionRule rule);

struct EvalOptions {
  InstructionRule instructions = InstructionRule::kOfficial;
  /// Consecutive distinct viewpoints must be joined by a graph edge (the Matterport3DSimulator
  /// eval raises otherwise; Speaker-Follower/EnvDrop do not check). Repeats are always fine.
  bool require_edges = true;
};

struct EvalReport {
  std::string split;  ///< name or file of the split scored
  Summary summary;
  std::vector<EpisodeScore> episodes;  ///< in split order
  std::size_t extra_ids = 0;           ///< results whose instr_id is not in the split (ignored)
  std::size_t duplicate_ids = 0;       ///< repeated instr_ids (only the first is scored)
  InstructionRule instructions = InstructionRule::kOfficial;  ///< the rule used
  std::size_t unscored_instructions = 0;  ///< instructions of the split the rule leaves out
  std::size_t unscored_results = 0;       ///< results for those instructions (ignored)
};

/// Scores results files against one split.
class Evaluator {
 public:
  /// `graphs` must outlive the evaluator. `split_source` names the split file in errors.
  /// Episode paths must be known, included viewpoints of their scans (else DataError naming the
  /// split, "instr_id X" and "path[k]", and the connectivity file for an excluded viewpoint).
  Evaluator(const graph::NavGraphSet& graphs, std::vector<data::Episode> episodes,
            std::string split_source);
  ~Evaluator();

  /// Every episode the rule scores (options.instructions) must have a result (else DataError:
  /// how many are missing and the first few ids); the instructions the rule leaves out are
  /// named in a warning (once per Evaluator) and results for them are ignored; other extra ids
  /// are ignored with a warning; a duplicated id is scored once, first entry
  /// wins, with a warning. Each scored trajectory must start at the episode's start, name only
  /// viewpoints of its scan and (with require_edges) move along graph edges, else DataError
  /// naming `results_source`, "entry N (instr_id X)" and "trajectory[k]". An episode whose goal
  /// cannot be reached from its start is the split's fault: DataError naming the split,
  /// "instr_id X", "path" and the connectivity file.
  EvalReport evaluate(const std::vector<AgentResult>& results, const std::string& results_source,
                      const EvalOptions& options = {}) const;
  /// Score a single trajectory for `episode` (same checks; `record` is used in errors).
  EpisodeScore score(const data::Episode& episode, const std::vector<TrajectoryPoint>& trajectory,
                     const std::string& results_source, const std::string& record,
                     const EvalOptions& options = {}) const;

  const std::vector<data::Episode>& episodes() const { return episodes_; }
  const ScanDistances& distances(const std::string& scan) const;

 private:
  /// Scores every episode with an entry (entry_of[i] = index into results, -1 = none) on up to
  /// default_num_threads() threads; results in split order. A bad entry -> the DataError of the
  /// first bad entry in split order, as a sequential loop would raise.
  std::vector<EpisodeScore> score_all(const std::vector<AgentResult>& results,
                                      const std::vector<std::ptrdiff_t>& entry_of,
                                      const std::string& source,
                                      const EvalOptions& options) const;
  const graph::NavGraphSet& graphs_;
  std::vector<data::Episode> episodes_;
  std::string split_source_;
  mutable std::atomic<bool> warned_unscored_{false};
  mutable std::unordered_map<std::string, std::unique_ptr<ScanDistances>> distances_;
};

/// Means over episodes (numpy pairwise summation), rates as count / n.
Summary summarize(const std::vector<EpisodeScore>& scores);

/// Metric building blocks over panorama indices of one scan.
std::vector<std::uint32_t> remove_consecutive_repeats(const std::vector<std::uint32_t>& points);
/// Dynamic time warping cost (m) of `query` against `reference` with cost d(q, r).
double dtw(const std::vector<std::uint32_t>& query, const std::vector<std::uint32_t>& reference,
           const ScanDistances& d);
/// exp(-dtw / (|reference| * 3)).
double ndtw(const std::vector<std::uint32_t>& query, const std::vector<std::uint32_t>& reference,
            const ScanDistances& d);
double cls(const std::vector<std::uint32_t>& query, const std::vector<std::uint32_t>& reference,
           const ScanDistances& d);

/// numpy's float64 add.reduce (pairwise summation, 8 accumulators, blocks of 128): bit-identical
/// to np.sum of the same values in the same order.
double numpy_sum(const double* values, std::size_t n);
/// np.mean / np.average: numpy_sum / n (NaN for n = 0, as numpy).
double numpy_mean(const std::vector<double>& values);

}  // namespace vln::eval
