// Statistics over seeds for comparing agents: means, sample standard deviations, Student's t
// intervals of a mean, paired differences; bootstrap intervals over seeds, houses and episodes,
// and sign-flip permutation p-values (vln_study report); and the comparison table vln_compare
// prints (rows = agents, columns = split x metric).
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "vln/eval/metrics.hpp"

namespace vln::eval {

/// Arithmetic mean; the values must not be empty.
double mean(const std::vector<double>& values);
/// Sample standard deviation (n - 1); 0 for fewer than two values.
double sample_sd(const std::vector<double>& values);

struct Interval {
  double low = 0, high = 0;
};
/// The two-sided `level` confidence interval of the mean of n >= 2 values, Student's t with
/// n - 1 degrees of freedom (seeds are few: the normal quantile would be too narrow).
Interval t_interval(const std::vector<double>& values, double level = 0.95);

/// b[i] - a[i] (the same sources in the same order: seeds paired); sizes must match.
std::vector<double> paired_differences(const std::vector<double>& a, const std::vector<double>& b);

/// One metric's per-episode values for several runs (seeds) of an agent on the same episodes.
struct EpisodeTable {
  std::vector<std::string> houses;        ///< per episode: its house (scan), the cluster
  std::vector<std::vector<double>> runs;  ///< runs[r][e]: run r's value on episode e
};

struct BootstrapOptions {
  int resamples = 2000;
  double level = 0.95;
  std::uint64_t seed = 1;  ///< the resampling is deterministic given it
};

/// A statistic with its interval and what it was computed over.
struct Estimate {
  double value = 0;
  Interval interval;
  std::size_t runs = 0, houses = 0, episodes = 0;
};

/// The mean over runs of each run's mean over the episodes, with a percentile interval from a
/// bootstrap that draws (with replacement) the runs, then the houses, then each drawn house's
/// episodes: the uncertainty of training (seeds) and of a finite set of test houses together.
/// Every run must cover the same episodes; DataError-free: sizes are checked (InternalError).
Estimate bootstrap_mean(const EpisodeTable& table, const BootstrapOptions& options = {});
/// The same of b - a, runs paired by index (the same seed) and episodes by index.
Estimate bootstrap_paired_difference(const EpisodeTable& a, const EpisodeTable& b,
                                     const BootstrapOptions& options = {});
/// Two-sided p-value of the mean of paired `differences` under H0 "each difference is as likely
/// negative as positive": the share of sign flips whose mean is at least as far from 0 as the
/// observed one, over all 2^n flips for n <= 20 (exact), else `samples` random flips from `seed`.
double sign_flip_p_value(const std::vector<double>& differences, int samples = 100000,
                         std::uint64_t seed = 1);

/// A metric of an eval::Summary as a comparison table shows it.
struct SummaryMetric {
  std::string key, header;
  bool percent;  ///< rates shown x100, as in the paper
  double (*get)(const Summary&);
};
/// ne, osr, sr, spl, tl, ndtw, sdtw, cls.
const std::vector<SummaryMetric>& summary_metrics();
/// The metric named `key`; another key -> DataError naming `source` and the key.
const SummaryMetric& summary_metric(const std::string& key, const std::string& source);

enum class Spread { kStandardDeviation, kConfidenceInterval };

/// "mean ± sd" or "mean [low, high]" (the mean's 95 % t interval); a single value alone; rates
/// x100 with one decimal, metres with two; `signed_value` shows the sign (differences).
std::string format_cell(const std::vector<double>& values, bool percent, bool signed_value,
                        Spread spread);

/// One row of a comparison: a label and, per split, one Summary per source (seed).
struct ComparisonRow {
  std::string label;
  std::size_t sources = 0;
  std::map<std::string, std::vector<Summary>> summaries;
};

/// The Markdown table: a row per ComparisonRow (n, then each split x metric cell), then per
/// (A, B) of `paired` a row "B − A (paired)" of the per-source differences. A pair naming no
/// row, or rows of different source counts -> DataError naming --paired.
std::string comparison_table(const std::vector<ComparisonRow>& rows,
                             const std::vector<std::string>& splits,
                             const std::vector<const SummaryMetric*>& metrics,
                             const std::vector<std::pair<std::string, std::string>>& paired,
                             Spread spread, const std::string& title = "");

}  // namespace vln::eval
