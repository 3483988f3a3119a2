#include "vln/train/curves.hpp"

#include <algorithm>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <utility>
#include <vector>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/viz/pictures.hpp"

namespace vln::train {

using nlohmann::json;

namespace {

// The causal predictor's fit and pull, when logged (numbers only: NaN is logged as null).
const std::pair<const char*, const char*> kDiagnosticKeys[] = {
    {"causal_r2", "R^2"},
    {"causal_r2_vs_copy", "R^2 vs copy baseline"},
    {"causal_grad_ratio", "grad norm ratio causal/IL"}};

// What a log holds to draw.
struct LoggedCurves {
  std::vector<double> iters;
  std::vector<std::string> term_names;  // in the agent's order, as first logged
  std::map<std::string, viz::Series> terms;
  std::map<std::string, viz::Series> sr, spl;  // speakers: BLEU, unpenalized BLEU
  std::map<std::string, viz::Series> diagnostics;
};

// One log record with its typed reads; a missing or ill-typed field names the log and the line.
struct LogRecord {
  const json& line;
  const std::string& log_path;
  std::string record;

  double number(const std::string& key) const {
    auto it = line.find(key);
    if (it == line.end() || !it->is_number())
      throw DataError(log_path, record, key, "expected a number");
    return it->get<double>();
  }
  std::string string(const std::string& key) const {
    auto it = line.find(key);
    if (it == line.end() || !it->is_string())
      throw DataError(log_path, record, key, "expected a string");
    return it->get<std::string>();
  }
};

void add_train_record(const LogRecord& r, LoggedCurves& out) {
  const double iter = r.number("iter");
  out.iters.push_back(iter);
  auto names = r.line.find("terms");
  if (names == r.line.end() || !names->is_array())
    throw DataError(r.log_path, r.record, "terms", "expected the names of the loss terms");
  for (const auto& name : *names) {
    if (!name.is_string())
      throw DataError(r.log_path, r.record, "terms", "expected the names of the loss terms");
    const auto key = name.get<std::string>();
    if (!out.terms.count(key)) out.term_names.push_back(key);
    auto& series = out.terms[key];
    series.x.push_back(iter);
    series.y.push_back(r.number("loss_" + key));
  }
  for (const auto& [key, label] : kDiagnosticKeys) {
    auto it = r.line.find(key);
    if (it == r.line.end() || !it->is_number()) continue;
    auto& series = out.diagnostics[key];
    series.label = label;
    series.x.push_back(iter);
    series.y.push_back(it->get<double>());
  }
}

void add_val_record(const LogRecord& r, LoggedCurves& out) {
  const double iter = r.number("iter");
  const auto split = r.string("split");
  const bool speaker = r.line.contains("bleu");  // a speaker's validation: BLEU x100
  auto& a = out.sr[split];
  a.label = split + (speaker ? " BLEU" : " SR");
  a.x.push_back(iter);
  a.y.push_back(speaker ? r.number("bleu") : 100 * r.number("sr"));
  auto& b = out.spl[split];
  b.label = split + (speaker ? " unpenalized BLEU" : " SPL");
  b.x.push_back(iter);
  b.y.push_back(speaker ? r.number("unpenalized_bleu") : 100 * r.number("spl"));
}

LoggedCurves read_curves(const std::string& log_path) {
  LoggedCurves out;
  std::istringstream in(io::read_file(log_path));
  std::string text;
  for (int line_no = 1; std::getline(in, text); ++line_no) {
    const auto line = json::parse(text, nullptr, false);
    const LogRecord record{line, log_path, "line " + std::to_string(line_no)};
    if (line.is_discarded() || !line.is_object())
      throw DataError(log_path, record.record, "", "not a JSON object");
    const auto type = record.string("type");
    record.number("iter");
    if (type == "train") add_train_record(record, out);
    if (type == "val") add_val_record(record, out);
  }
  return out;
}

// Per-iteration losses are noisy at batch 32: a trailing mean over ~1/40 of the run.
std::vector<double> smoothed(const std::vector<double>& y) {
  const std::size_t window = std::clamp<std::size_t>(y.size() / 40, 1, 50);
  std::vector<double> out(y.size());
  double sum = 0;
  for (std::size_t i = 0; i < y.size(); ++i) {
    sum += y[i];
    if (i >= window) sum -= y[i - window];
    out[i] = sum / static_cast<double>(std::min(i + 1, window));
  }
  return out;
}

std::vector<viz::Chart> training_charts(LoggedCurves& curves) {
  std::vector<viz::Chart> charts;
  for (const auto& name : curves.term_names) {
    auto& series = curves.terms[name];
    series.y = smoothed(series.y);
    charts.push_back({"loss term \"" + name + "\" (sum over steps), train, trailing mean",
                      "iteration",
                      name == "causal" ? "standardised MSE" : "nats",
                      {series}});
  }
  if (!curves.diagnostics.empty()) {
    viz::Chart chart{
        "causal module: fit (train, trailing mean) and gradient ratio", "iteration", "", {}};
    for (const auto& [key, label] : kDiagnosticKeys) {
      auto it = curves.diagnostics.find(key);
      if (it == curves.diagnostics.end()) continue;
      if (std::string(key) != "causal_grad_ratio") it->second.y = smoothed(it->second.y);
      chart.series.push_back(it->second);
    }
    charts.push_back(std::move(chart));
  }
  viz::Chart val{"greedy validation", "iteration", "%", {}};
  for (auto& [split, series] : curves.sr) val.series.push_back(series);
  for (auto& [split, series] : curves.spl) val.series.push_back(series);
  charts.push_back(std::move(val));
  // One x axis for all panels: iteration 0 to the last one logged.
  double last = curves.iters.empty() ? 1.0 : curves.iters.back();
  for (const auto& [split, series] : curves.sr) last = std::max(last, series.x.back());
  for (auto& chart : charts) chart.x_min = 0, chart.x_max = last;
  return charts;
}

}  // namespace

void write_training_curves(const std::string& log_path, const std::string& png_path) {
  auto curves = read_curves(log_path);
  viz::write_charts_png(png_path, training_charts(curves));
}

}  // namespace vln::train
