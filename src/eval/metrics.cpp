#include "vln/eval/metrics.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <unordered_map>

#include "vln/core/error.hpp"
#include "vln/core/log.hpp"
#include "vln/core/thread_pool.hpp"
#include "vln/graph/nav_graph.hpp"

namespace vln::eval {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();

}  // namespace

// ---- ScanDistances ------------------------------------------------------------------------

ScanDistances::ScanDistances(const graph::ScanGraph& graph) : graph_(graph) {}

std::size_t ScanDistances::sources_computed() const {
  return graph_.rows_computed();
}

const std::vector<double>& ScanDistances::from(std::uint32_t source) const {
  return graph_.distances_from(source);
}

// ---- metric building blocks ---------------------------------------------------------------

std::vector<std::uint32_t> remove_consecutive_repeats(const std::vector<std::uint32_t>& points) {
  std::vector<std::uint32_t> out;
  out.reserve(points.size());
  for (auto p : points)
    if (out.empty() || out.back() != p) out.push_back(p);
  return out;
}

double dtw(const std::vector<std::uint32_t>& query, const std::vector<std::uint32_t>& reference,
           const ScanDistances& d) {
  const std::size_t n = query.size(), m = reference.size();
  std::vector<double> prev(m + 1, kInf), cur(m + 1, kInf);
  prev[0] = 0.0;
  for (std::size_t i = 1; i <= n; ++i) {
    const std::vector<double>& row = d.from(query[i - 1]);
    cur[0] = kInf;
    for (std::size_t j = 1; j <= m; ++j) {
      double best = std::min({prev[j], cur[j - 1], prev[j - 1]});
      cur[j] = row[reference[j - 1]] + best;
    }
    std::swap(prev, cur);
  }
  return prev[m];
}

double ndtw(const std::vector<std::uint32_t>& query, const std::vector<std::uint32_t>& reference,
            const ScanDistances& d) {
  return std::exp(-dtw(query, reference, d) /
                  (kSuccessDistance * static_cast<double>(reference.size())));
}

namespace {
double path_length(const std::vector<std::uint32_t>& points, const ScanDistances& d) {
  std::vector<double> legs;
  for (std::size_t k = 1; k < points.size(); ++k) legs.push_back(d(points[k - 1], points[k]));
  return numpy_sum(legs.data(), legs.size());
}
}  // namespace

double cls(const std::vector<std::uint32_t>& query, const std::vector<std::uint32_t>& reference,
           const ScanDistances& d) {
  std::vector<double> coverage;
  coverage.reserve(reference.size());
  for (auto r : reference) {
    const std::vector<double>& row = d.from(r);
    double nearest = kInf;
    for (auto q : query) nearest = std::min(nearest, row[q]);
    coverage.push_back(std::exp(-nearest / kSuccessDistance));
  }
  const double pc = numpy_mean(coverage);
  const double expected = pc * path_length(reference, d);
  const double denominator = expected + std::abs(expected - path_length(query, d));
  const double ls = denominator == 0.0 ? 1.0 : expected / denominator;
  return pc * ls;
}

double numpy_sum(const double* a, std::size_t n) {
  if (n < 8) {
    double res = 0.0;
    for (std::size_t i = 0; i < n; ++i) res += a[i];
    return res;
  }
  if (n <= 128) {
    double r[8];
    for (int j = 0; j < 8; ++j) r[j] = a[j];
    std::size_t i = 8;
    for (; i < n - (n % 8); i += 8)
      for (int j = 0; j < 8; ++j) r[j] += a[i + static_cast<std::size_t>(j)];
    double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
    for (; i < n; ++i) res += a[i];
    return res;
  }
  std::size_t n2 = n / 2;
  n2 -= n2 % 8;
  return numpy_sum(a, n2) + numpy_sum(a + n2, n - n2);
}

double numpy_mean(const std::vector<double>& values) {
  if (values.empty()) return std::numeric_limits<double>::quiet_NaN();
  return numpy_sum(values.data(), values.size()) / static_cast<double>(values.size());
}

Summary summarize(const std::vector<EpisodeScore>& scores) {
  Summary s;
  s.episodes = scores.size();
  auto mean_of = [&scores](auto field) {
    std::vector<double> v;
    v.reserve(scores.size());
    for (const auto& e : scores) v.push_back(static_cast<double>(field(e)));
    return numpy_mean(v);
  };
  s.nav_error = mean_of([](const EpisodeScore& e) { return e.nav_error; });
  s.oracle_error = mean_of([](const EpisodeScore& e) { return e.oracle_error; });
  s.steps = mean_of([](const EpisodeScore& e) { return e.steps; });
  s.trajectory_length = mean_of([](const EpisodeScore& e) { return e.trajectory_length; });
  s.spl = mean_of([](const EpisodeScore& e) { return e.spl; });
  s.ndtw = mean_of([](const EpisodeScore& e) { return e.ndtw; });
  s.sdtw = mean_of([](const EpisodeScore& e) { return e.sdtw; });
  s.cls = mean_of([](const EpisodeScore& e) { return e.cls; });
  std::size_t successes = 0, oracle = 0;
  for (const auto& e : scores) {
    successes += e.success ? 1 : 0;
    oracle += e.oracle_success ? 1 : 0;
  }
  const double n = static_cast<double>(scores.size());
  s.success_rate = scores.empty() ? std::nan("") : static_cast<double>(successes) / n;
  s.oracle_rate = scores.empty() ? std::nan("") : static_cast<double>(oracle) / n;
  return s;
}

// ---- Evaluator ----------------------------------------------------------------------------

namespace {

// An episode's path must be walkable: known viewpoints of its scan that MatterSim navigates
// (included). A path that breaks this is the split's fault, not a results file's.
void check_path(const data::Episode& e, const graph::ScanGraph& g, const std::string& split,
                const std::string& record) {
  for (std::size_t k = 0; k < e.path.size(); ++k) {
    auto field = [k] { return "path[" + std::to_string(k) + "]"; };  // built only for an error
    const auto ix = g.index(e.path[k]);
    if (!ix)
      throw DataError(split, record, field(),
                      "viewpoint " + e.path[k] + " is not in scan " + e.scan);
    if (!g.included(*ix))
      throw DataError(split, record, field(),
                      "viewpoint " + e.path[k] + " is excluded (\"included\": false) in " +
                          (g.source().empty() ? "scan " + e.scan : g.source()) +
                          ": agents never stand there, so no episode can start, pass or end there");
  }
}

}  // namespace

Evaluator::Evaluator(const graph::NavGraphSet& graphs, std::vector<data::Episode> episodes,
                     std::string split_source)
    : graphs_(graphs), episodes_(std::move(episodes)), split_source_(std::move(split_source)) {
  bool any_goal = false;
  for (const auto& e : episodes_) {
    const std::string record = "instr_id " + e.instr_id;
    if (!graphs_.has_scan(e.scan))
      throw DataError(split_source_, record, "scan",
                      "scan " + e.scan + " is not in the connectivity directory " + graphs_.dir());
    check_path(e, graphs_.scan(e.scan), split_source_, record);
    any_goal = any_goal || e.path.size() >= 2;
  }
  if (!episodes_.empty() && !any_goal)
    throw DataError(split_source_, "", "path",
                    "no episode has a goal (paths hold only the start, as in R2R test): this split "
                    "cannot be scored locally");
}

Evaluator::~Evaluator() = default;

const ScanDistances& Evaluator::distances(const std::string& scan) const {
  auto it = distances_.find(scan);
  if (it == distances_.end())
    it = distances_.emplace(scan, std::make_unique<ScanDistances>(graphs_.scan(scan))).first;
  return *it->second;
}

EpisodeScore Evaluator::score(const data::Episode& episode,
                              const std::vector<TrajectoryPoint>& trajectory,
                              const std::string& source, const std::string& record,
                              const EvalOptions& options) const {
  const graph::ScanGraph& g = graphs_.scan(episode.scan);
  const ScanDistances& d = distances(episode.scan);
  std::vector<std::uint32_t> reference(episode.path.size());
  for (std::size_t k = 0; k < episode.path.size(); ++k)
    reference[k] = static_cast<std::uint32_t>(*g.index(episode.path[k]));
  const std::uint32_t start = reference.front(), goal = reference.back();
  if (!std::isfinite(d(start, goal)))
    throw DataError(split_source_, "instr_id " + episode.instr_id, "path",
                    "the goal " + episode.path.back() + " cannot be reached from the start " +
                        episode.path.front() + " over the navigation graph of " +
                        (g.source().empty() ? "scan " + episode.scan : g.source()));
  if (trajectory.empty())
    throw DataError(source, record, "trajectory", "empty (must start with the start viewpoint)");
  std::vector<std::uint32_t> q(trajectory.size());
  for (std::size_t k = 0; k < trajectory.size(); ++k) {
    const std::string& vp = trajectory[k].viewpoint;
    auto ix = g.index(vp);
    // Built only for an error, not for every point.
    auto field = [k] { return "trajectory[" + std::to_string(k) + "]"; };
    if (!ix)
      throw DataError(source, record, field(),
                      "unknown viewpoint " + vp + " (not in scan " + episode.scan + ")");
    q[k] = static_cast<std::uint32_t>(*ix);
    if (k == 0 && vp != episode.path.front())
      throw DataError(
          source, record, field(),
          "expected the episode's start viewpoint " + episode.path.front() + ", got " + vp);
    if (k > 0 && options.require_edges && q[k] != q[k - 1] && !g.adjacent(q[k - 1], q[k]))
      throw DataError(source, record, field(),
                      "viewpoint " + vp + " is not adjacent to the previous viewpoint " +
                          trajectory[k - 1].viewpoint + " in scan " + episode.scan +
                          " (agents move along navigation-graph edges; repeats are fine)");
  }

  EpisodeScore s;
  s.instr_id = episode.instr_id;
  s.scan = episode.scan;
  s.steps = static_cast<int>(trajectory.size()) - 1;
  s.nav_error = d(q.back(), goal);
  s.oracle_error = d(q.front(), goal);
  for (std::size_t k = 1; k < q.size(); ++k) {
    s.oracle_error = std::min(s.oracle_error, d(q[k], goal));
    s.trajectory_length += d(q[k - 1], q[k]);  // sequential, as the Python loop
  }
  if (!std::isfinite(s.trajectory_length) || !std::isfinite(s.nav_error))
    throw DataError(source, record, "trajectory",
                    "the trajectory leaves the goal's connected component in scan " + episode.scan);
  s.shortest_length = d(start, goal);
  s.success = s.nav_error < kSuccessDistance;
  s.oracle_success = s.oracle_error < kSuccessDistance;
  const double denominator = std::max(s.trajectory_length, s.shortest_length);
  s.spl = !s.success ? 0.0 : denominator == 0.0 ? 1.0 : s.shortest_length / denominator;
  const std::vector<std::uint32_t> points = remove_consecutive_repeats(q);
  s.ndtw = ndtw(points, reference, d);
  s.sdtw = s.success ? s.ndtw : 0.0;
  s.cls = cls(points, reference, d);
  return s;
}

namespace {

// "a, b, c" of the first `limit` ids, then ", ..." if there are more.
std::string first_ids(const std::vector<std::string>& ids, std::size_t total, std::size_t limit) {
  std::string out;
  for (std::size_t k = 0; k < ids.size() && k < limit; ++k) out += (k > 0 ? ", " : "") + ids[k];
  return out + (total > limit ? ", ..." : "");
}

}  // namespace

const char* instruction_rule_key(InstructionRule rule) {
  return rule == InstructionRule::kOfficial ? "official" : "all";
}

const char* instruction_rule_text(InstructionRule rule) {
  return rule == InstructionRule::kOfficial
             ? "instructions <path_id>_0..2 of each path, as the official eval.py"
             : "every instruction of the split";
}

bool is_scored(const data::Episode& episode, InstructionRule rule) {
  return rule == InstructionRule::kAll || episode.instruction_index < kOfficialInstructionsPerPath;
}

std::vector<EpisodeScore> Evaluator::score_all(const std::vector<AgentResult>& results,
                                               const std::vector<std::ptrdiff_t>& entry_of,
                                               const std::string& source,
                                               const EvalOptions& options) const {
  std::vector<std::size_t> scored;  // episode indices with an entry, in split order
  for (std::size_t i = 0; i < episodes_.size(); ++i)
    if (entry_of[i] >= 0) scored.push_back(i);
  // The per-scan distance tables are created here, so the workers only read the map.
  for (auto i : scored) distances(episodes_[i].scan);
  std::vector<EpisodeScore> out(scored.size());
  auto score_one = [&](std::size_t k) {
    const std::size_t i = scored[k], n = static_cast<std::size_t>(entry_of[i]);
    out[k] =
        score(episodes_[i], results[n].trajectory, source,
              "entry " + std::to_string(n) + " (instr_id " + results[n].instr_id + ")", options);
    out[k].episode_index = i;
  };
  try {
    parallel_for(scored.size(), default_num_threads(), score_one);
  } catch (const DataError&) {
    // Which worker failed first is a race: the error reported is the first in split order.
    for (std::size_t k = 0; k < scored.size(); ++k) score_one(k);
    throw;
  }
  return out;
}

EvalReport Evaluator::evaluate(const std::vector<AgentResult>& results, const std::string& source,
                               const EvalOptions& options) const {
  std::unordered_map<std::string, std::size_t> known;  // instr_id -> episode index
  known.reserve(episodes_.size());
  for (std::size_t i = 0; i < episodes_.size(); ++i) known.emplace(episodes_[i].instr_id, i);
  EvalReport report;
  report.split = split_source_;
  report.instructions = options.instructions;
  std::vector<std::string> unscored;
  for (const auto& e : episodes_)
    if (!is_scored(e, options.instructions)) unscored.push_back(e.instr_id);
  report.unscored_instructions = unscored.size();

  std::vector<std::ptrdiff_t> entry_of(episodes_.size(), -1);
  std::vector<std::string> extra_examples;
  for (std::size_t n = 0; n < results.size(); ++n) {
    auto it = known.find(results[n].instr_id);
    if (it == known.end()) {
      if (++report.extra_ids <= 3) extra_examples.push_back(results[n].instr_id);
    } else if (!is_scored(episodes_[it->second], options.instructions)) {
      ++report.unscored_results;
    } else if (entry_of[it->second] >= 0) {
      ++report.duplicate_ids;
    } else {
      entry_of[it->second] = static_cast<std::ptrdiff_t>(n);
    }
  }
  std::size_t missing = 0, wanted = 0;
  std::vector<std::string> missing_examples;
  for (std::size_t i = 0; i < episodes_.size(); ++i) {
    if (!is_scored(episodes_[i], options.instructions)) continue;
    ++wanted;
    if (entry_of[i] < 0 && ++missing <= 5) missing_examples.push_back(episodes_[i].instr_id);
  }
  if (missing > 0)
    throw DataError(source, "", "instr_id",
                    "missing " + std::to_string(missing) + " of " + std::to_string(wanted) +
                        " instruction ids of " + split_source_ +
                        " (first: " + first_ids(missing_examples, missing, 5) + "); scored are " +
                        instruction_rule_text(options.instructions));
  if (!unscored.empty() && !warned_unscored_.exchange(true))
    VLN_WARN(split_source_ << ": scoring " << instruction_rule_text(options.instructions)
                           << "; ignoring " << unscored.size() << " other instruction(s) ("
                           << first_ids(unscored, unscored.size(), 5)
                           << "; vln_eval --all-instructions scores every instruction)");
  if (report.extra_ids > 0)
    VLN_WARN(source << ": ignoring " << report.extra_ids << " result(s) whose instr_id is not in "
                    << split_source_ << " (e.g. " << first_ids(extra_examples, report.extra_ids, 3)
                    << ")");
  if (report.duplicate_ids > 0)
    VLN_WARN(source << ": " << report.duplicate_ids
                    << " duplicated instr_id(s); only the first entry of each is scored");
  report.episodes = score_all(results, entry_of, source, options);
  report.summary = summarize(report.episodes);
  return report;
}

}  // namespace vln::eval
