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

void write_training_curves(const std::string& log_path, const std::string& png_path) {
  std::vector<double> iters;
  std::vector<std::string> term_names;  // in the agent's order, as first logged
  std::map<std::string, viz::Series> terms;
  std::map<std::string, viz::Series> sr, spl;  // speakers: BLEU, unpenalized BLEU
  // The causal predictor's fit and pull, when logged (numbers only: NaN is logged as null).
  const std::pair<const char*, const char*> diagnostic_keys[] = {
      {"causal_r2", "R^2"},
      {"causal_r2_vs_copy", "R^2 vs copy baseline"},
      {"causal_grad_ratio", "grad norm ratio causal/IL"}};
  std::map<std::string, viz::Series> diagnostics;
  std::istringstream in(io::read_file(log_path));
  std::string text;
  for (int line_no = 1; std::getline(in, text); ++line_no) {
    const std::string record = "line " + std::to_string(line_no);
    auto line = json::parse(text, nullptr, false);
    if (line.is_discarded() || !line.is_object())
      throw DataError(log_path, record, "", "not a JSON object");
    auto number = [&](const char* key) {
      auto it = line.find(key);
      if (it == line.end() || !it->is_number())
        throw DataError(log_path, record, key, "expected a number");
      return it->get<double>();
    };
    auto string = [&](const char* key) {
      auto it = line.find(key);
      if (it == line.end() || !it->is_string())
        throw DataError(log_path, record, key, "expected a string");
      return it->get<std::string>();
    };
    const auto type = string("type");
    const double iter = number("iter");
    if (type == "train") {
      iters.push_back(iter);
      auto names = line.find("terms");
      if (names == line.end() || !names->is_array())
        throw DataError(log_path, record, "terms", "expected the names of the loss terms");
      for (const auto& name : *names) {
        if (!name.is_string())
          throw DataError(log_path, record, "terms", "expected the names of the loss terms");
        const auto key = name.get<std::string>();
        if (!terms.count(key)) term_names.push_back(key);
        auto& series = terms[key];
        series.x.push_back(iter);
        series.y.push_back(number(("loss_" + key).c_str()));
      }
      for (const auto& [key, label] : diagnostic_keys) {
        auto it = line.find(key);
        if (it == line.end() || !it->is_number()) continue;
        auto& series = diagnostics[key];
        series.label = label;
        series.x.push_back(iter);
        series.y.push_back(it->get<double>());
      }
    } else if (type == "val") {
      const auto split = string("split");
      const bool speaker = line.contains("bleu");  // a speaker's validation: BLEU x100
      auto& a = sr[split];
      a.label = split + (speaker ? " BLEU" : " SR");
      a.x.push_back(iter);
      a.y.push_back(speaker ? number("bleu") : 100 * number("sr"));
      auto& b = spl[split];
      b.label = split + (speaker ? " unpenalized BLEU" : " SPL");
      b.x.push_back(iter);
      b.y.push_back(speaker ? number("unpenalized_bleu") : 100 * number("spl"));
    }
  }
  // Per-iteration losses are noisy at batch 32: a trailing mean over ~1/40 of the run.
  auto smoothed = [](const std::vector<double>& y) {
    const std::size_t window = std::clamp<std::size_t>(y.size() / 40, 1, 50);
    std::vector<double> out(y.size());
    double sum = 0;
    for (std::size_t i = 0; i < y.size(); ++i) {
      sum += y[i];
      if (i >= window) sum -= y[i - window];
      out[i] = sum / static_cast<double>(std::min(i + 1, window));
    }
    return out;
  };
  std::vector<viz::Chart> charts;
  for (const auto& name : term_names) {
    auto& series = terms[name];
    series.y = smoothed(series.y);
    charts.push_back({"loss term \"" + name + "\" (sum over steps), train, trailing mean",
                      "iteration",
                      name == "causal" ? "standardised MSE" : "nats",
                      {series}});
  }
  if (!diagnostics.empty()) {
    viz::Chart chart{"causal module: fit (train, trailing mean) and gradient ratio", "iteration",
                     "", {}};
    for (const auto& [key, label] : diagnostic_keys) {
      auto it = diagnostics.find(key);
      if (it == diagnostics.end()) continue;
      if (std::string(key) != "causal_grad_ratio") it->second.y = smoothed(it->second.y);
      chart.series.push_back(it->second);
    }
    charts.push_back(std::move(chart));
  }
  viz::Chart val{"greedy validation", "iteration", "%", {}};
  for (auto& [split, series] : sr) val.series.push_back(series);
  for (auto& [split, series] : spl) val.series.push_back(series);
  charts.push_back(std::move(val));
  // One x axis for all panels: iteration 0 to the last one logged.
  double last = iters.empty() ? 1.0 : iters.back();
  for (const auto& [split, series] : sr) last = std::max(last, series.x.back());
  for (auto& chart : charts) chart.x_min = 0, chart.x_max = last;
  viz::write_charts_png(png_path, charts);
}

}  // namespace vln::train
