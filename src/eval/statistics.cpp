#include "vln/eval/statistics.hpp"

#include <boost/math/distributions/students_t.hpp>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <iomanip>
#include <sstream>

#include "vln/core/error.hpp"
#include "vln/core/rng.hpp"

namespace vln::eval {

double mean(const std::vector<double>& values) {
  VLN_CHECK(!values.empty(), "mean of no values");
  double s = 0;
  for (double x : values) s += x;
  return s / static_cast<double>(values.size());
}

double sample_sd(const std::vector<double>& values) {
  if (values.size() < 2) return 0.0;
  const double m = mean(values);
  double s = 0;
  for (double x : values) s += (x - m) * (x - m);
  return std::sqrt(s / static_cast<double>(values.size() - 1));
}

Interval t_interval(const std::vector<double>& values, double level) {
  VLN_CHECK(values.size() >= 2 && level > 0 && level < 1, values.size()
                                                              << " values, level " << level);
  const double n = static_cast<double>(values.size());
  const boost::math::students_t t(n - 1);
  const double half = boost::math::quantile(boost::math::complement(t, (1 - level) / 2)) *
                      sample_sd(values) / std::sqrt(n);
  const double m = mean(values);
  return {m - half, m + half};
}

std::vector<double> paired_differences(const std::vector<double>& a, const std::vector<double>& b) {
  VLN_CHECK(a.size() == b.size(), a.size() << " vs " << b.size() << " paired values");
  std::vector<double> out;
  out.reserve(a.size());
  for (std::size_t i = 0; i < a.size(); ++i) out.push_back(b[i] - a[i]);
  return out;
}

namespace {

// Episode indices grouped by house, houses in order of first appearance.
std::vector<std::vector<std::size_t>> episodes_by_house(const std::vector<std::string>& houses) {
  std::vector<std::vector<std::size_t>> groups;
  std::map<std::string, std::size_t> index;
  for (std::size_t e = 0; e < houses.size(); ++e) {
    auto [it, added] = index.emplace(houses[e], groups.size());
    if (added) groups.emplace_back();
    groups[it->second].push_back(e);
  }
  return groups;
}

double draw_index(Rng& rng, std::size_t n) {
  return static_cast<double>(rng.uniform_int(0, static_cast<std::int64_t>(n) - 1));
}

// The type-7 (linear) quantile of sorted values.
double quantile(const std::vector<double>& sorted, double q) {
  const double at = q * static_cast<double>(sorted.size() - 1);
  const auto below = static_cast<std::size_t>(std::floor(at));
  const auto above = std::min(below + 1, sorted.size() - 1);
  return sorted[below] + (at - static_cast<double>(below)) * (sorted[above] - sorted[below]);
}

// One bootstrap draw's statistic: runs, then houses, then each house's episodes.
double resampled_mean(const EpisodeTable& table,
                      const std::vector<std::vector<std::size_t>>& groups, Rng& rng) {
  std::vector<std::size_t> episodes;
  for (std::size_t h = 0; h < groups.size(); ++h) {
    const auto& group = groups[static_cast<std::size_t>(draw_index(rng, groups.size()))];
    for (std::size_t k = 0; k < group.size(); ++k)
      episodes.push_back(group[static_cast<std::size_t>(draw_index(rng, group.size()))]);
  }
  double total = 0;
  const std::size_t runs = table.runs.size();
  for (std::size_t r = 0; r < runs; ++r) {
    const auto& run = table.runs[static_cast<std::size_t>(draw_index(rng, runs))];
    double sum = 0;
    for (auto e : episodes) sum += run[e];
    total += sum / static_cast<double>(episodes.size());
  }
  return total / static_cast<double>(runs);
}

}  // namespace

Estimate bootstrap_mean(const EpisodeTable& table, const BootstrapOptions& options) {
  VLN_CHECK(!table.runs.empty() && !table.houses.empty() && options.resamples >= 1,
            table.runs.size() << " runs, " << table.houses.size() << " episodes");
  for (const auto& run : table.runs)
    VLN_CHECK(run.size() == table.houses.size(),
              run.size() << " values for " << table.houses.size() << " episodes");
  const auto groups = episodes_by_house(table.houses);
  Estimate out;
  out.runs = table.runs.size();
  out.houses = groups.size();
  out.episodes = table.houses.size();
  std::vector<double> run_means;
  for (const auto& run : table.runs) run_means.push_back(mean(run));
  out.value = mean(run_means);
  Rng rng(options.seed);
  std::vector<double> draws;
  draws.reserve(static_cast<std::size_t>(options.resamples));
  for (int b = 0; b < options.resamples; ++b) draws.push_back(resampled_mean(table, groups, rng));
  std::sort(draws.begin(), draws.end());
  const double tail = (1 - options.level) / 2;
  out.interval = {quantile(draws, tail), quantile(draws, 1 - tail)};
  return out;
}

Estimate bootstrap_paired_difference(const EpisodeTable& a, const EpisodeTable& b,
                                     const BootstrapOptions& options) {
  VLN_CHECK(a.runs.size() == b.runs.size() && a.houses == b.houses,
            a.runs.size() << " vs " << b.runs.size() << " runs, or other episodes");
  EpisodeTable difference{a.houses, {}};
  for (std::size_t r = 0; r < a.runs.size(); ++r)
    difference.runs.push_back(paired_differences(a.runs[r], b.runs[r]));
  return bootstrap_mean(difference, options);
}

double sign_flip_p_value(const std::vector<double>& differences, int samples,
                         std::uint64_t seed) {
  VLN_CHECK(!differences.empty() && samples >= 1, differences.size() << " differences");
  const std::size_t n = differences.size();
  // Compare sums (the same order as means) with a relative tolerance for rounding.
  double observed = 0;
  for (double d : differences) observed += d;
  const double threshold = std::abs(observed) * (1 - 1e-12);
  const auto extreme = [&](const auto& sign_of) {
    double sum = 0;
    for (std::size_t i = 0; i < n; ++i) sum += sign_of(i) * differences[i];
    return std::abs(sum) >= threshold;
  };
  std::uint64_t hits = 0, total = 0;
  if (n <= 20) {
    for (std::uint64_t mask = 0; mask < (std::uint64_t{1} << n); ++mask, ++total)
      hits += extreme([mask](std::size_t i) { return (mask >> i) & 1 ? -1.0 : 1.0; });
  } else {
    Rng rng(seed);
    for (; total < static_cast<std::uint64_t>(samples); ++total) {
      std::vector<double> signs(n);
      for (auto& s : signs) s = rng.bernoulli(0.5) ? -1.0 : 1.0;
      hits += extreme([&signs](std::size_t i) { return signs[i]; });
    }
  }
  return static_cast<double>(hits) / static_cast<double>(total);
}

const std::vector<SummaryMetric>& summary_metrics() {
  static const std::vector<SummaryMetric> metrics = {
      {"ne", "NE", false, [](const Summary& s) { return s.nav_error; }},
      {"osr", "OSR", true, [](const Summary& s) { return s.oracle_rate; }},
      {"sr", "SR", true, [](const Summary& s) { return s.success_rate; }},
      {"spl", "SPL", true, [](const Summary& s) { return s.spl; }},
      {"tl", "TL", false, [](const Summary& s) { return s.trajectory_length; }},
      {"ndtw", "nDTW", true, [](const Summary& s) { return s.ndtw; }},
      {"sdtw", "SDTW", true, [](const Summary& s) { return s.sdtw; }},
      {"cls", "CLS", true, [](const Summary& s) { return s.cls; }},
  };
  return metrics;
}

const SummaryMetric& summary_metric(const std::string& key, const std::string& source) {
  for (const auto& m : summary_metrics())
    if (m.key == key) return m;
  throw DataError(source, "", key,
                  "unknown metric; expected ne, osr, sr, spl, tl, ndtw, sdtw or cls");
}

std::string format_cell(const std::vector<double>& values, bool percent, bool signed_value,
                        Spread spread) {
  std::ostringstream os;
  const double scale = percent ? 100.0 : 1.0;
  os << std::fixed << std::setprecision(percent ? 1 : 2);
  if (signed_value) os << std::showpos;
  os << mean(values) * scale;
  if (values.size() < 2) return os.str();
  if (spread == Spread::kStandardDeviation) {
    os << std::noshowpos << " ± " << sample_sd(values) * scale;
  } else {
    const Interval ci = t_interval(values);
    os << " [" << ci.low * scale << ", " << ci.high * scale << "]";
  }
  return os.str();
}

namespace {

std::vector<double> values_of(const ComparisonRow& row, const std::string& split,
                              const SummaryMetric& metric) {
  std::vector<double> out;
  for (const auto& s : row.summaries.at(split)) out.push_back(metric.get(s));
  return out;
}

const ComparisonRow& row_named(const std::vector<ComparisonRow>& rows, const std::string& label,
                               const std::string& pair) {
  for (const auto& row : rows)
    if (row.label == label) return row;
  throw DataError("--paired", "", pair, "expected A:B naming two --row labels");
}

void header(std::ostringstream& table, const std::vector<std::string>& splits,
            const std::vector<const SummaryMetric*>& metrics) {
  table << "| agent | n |";
  for (const auto& split : splits)
    for (const auto* m : metrics) table << ' ' << split << ' ' << m->header << " |";
  table << "\n|---|---|";
  for (std::size_t i = 0; i < splits.size() * metrics.size(); ++i) table << "---|";
  table << '\n';
}

}  // namespace

std::string comparison_table(const std::vector<ComparisonRow>& rows,
                             const std::vector<std::string>& splits,
                             const std::vector<const SummaryMetric*>& metrics,
                             const std::vector<std::pair<std::string, std::string>>& paired,
                             Spread spread, const std::string& title) {
  std::ostringstream table;
  if (!title.empty()) table << "### " << title << "\n\n";
  header(table, splits, metrics);
  for (const auto& row : rows) {
    table << "| " << row.label << " | " << row.sources << " |";
    for (const auto& split : splits)
      for (const auto* m : metrics)
        table << ' ' << format_cell(values_of(row, split, *m), m->percent, false, spread) << " |";
    table << '\n';
  }
  for (const auto& [first, second] : paired) {
    const std::string pair = first + ":" + second;
    const ComparisonRow& a = row_named(rows, first, pair);
    const ComparisonRow& b = row_named(rows, second, pair);
    if (a.sources != b.sources)
      throw DataError("--paired", "", pair, "rows have different numbers of sources");
    table << "| " << b.label << " − " << a.label << " (paired) | " << a.sources << " |";
    for (const auto& split : splits)
      for (const auto* m : metrics) {
        const auto diff = paired_differences(values_of(a, split, *m), values_of(b, split, *m));
        table << ' ' << format_cell(diff, m->percent, true, spread) << " |";
      }
    table << '\n';
  }
  return table.str();
}

}  // namespace vln::eval
