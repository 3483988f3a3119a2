#include "vln/eval/statistics.hpp"

#include <boost/math/distributions/students_t.hpp>
#include <cmath>
#include <iomanip>
#include <sstream>

#include "vln/core/error.hpp"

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
