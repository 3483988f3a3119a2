// vln_compare: score groups of results files side by side and print one comparison table in the
// layout of the paper's R2R table (rows = agents, columns = split x metric), with mean and
// standard deviation over seeds and paired differences between two groups.
//
//   vln_compare --data DIR --splits val_seen,val_unseen
//     --row "Shortest=runs/agents/shortest_{split}.json"
//     --row "Seq2Seq=runs/s2s_s1,runs/s2s_s2,runs/s2s_s3"
//     --row "+ CUM=runs/s2s_causal_s1,runs/s2s_causal_s2,runs/s2s_causal_s3"
//     --paired "Seq2Seq:+ CUM" --out eval/report.md
//
// A source is a run directory (its results_<split>.json, the results of its selected checkpoint,
// is scored; vln_eval --run --checkpoint last|FILE writes other names) or a file path in which
// "{split}" is replaced by the split name. Every file is scored by vln::eval, the same code path
// as vln_eval.
#include <CLI/CLI.hpp>
#include <boost/math/distributions/students_t.hpp>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>

#include "common/cli_main.hpp"
#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/data/dataset.hpp"
#include "vln/eval/metrics.hpp"
#include "vln/eval/results.hpp"
#include "vln/graph/nav_graph.hpp"

namespace {

using vln::DataError;

struct Metric {
  std::string key, header;
  bool percent;  ///< rates shown x100, as in the paper
  double (*get)(const vln::eval::Summary&);
};

const std::vector<Metric>& all_metrics() {
  static const std::vector<Metric> metrics = {
      {"ne", "NE", false, [](const vln::eval::Summary& s) { return s.nav_error; }},
      {"osr", "OSR", true, [](const vln::eval::Summary& s) { return s.oracle_rate; }},
      {"sr", "SR", true, [](const vln::eval::Summary& s) { return s.success_rate; }},
      {"spl", "SPL", true, [](const vln::eval::Summary& s) { return s.spl; }},
      {"tl", "TL", false, [](const vln::eval::Summary& s) { return s.trajectory_length; }},
      {"ndtw", "nDTW", true, [](const vln::eval::Summary& s) { return s.ndtw; }},
      {"sdtw", "SDTW", true, [](const vln::eval::Summary& s) { return s.sdtw; }},
      {"cls", "CLS", true, [](const vln::eval::Summary& s) { return s.cls; }},
  };
  return metrics;
}

std::vector<std::string> split_list(const std::string& text, char sep) {
  std::vector<std::string> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, sep))
    if (!item.empty()) out.push_back(item);
  return out;
}

// A run's results that predate its selected checkpoint were decoded from an earlier one.
void warn_if_older_than_checkpoint(const std::string& results, const std::string& checkpoint) {
  std::error_code ec_results, ec_checkpoint;
  const auto results_time = std::filesystem::last_write_time(results, ec_results);
  const auto checkpoint_time = std::filesystem::last_write_time(checkpoint, ec_checkpoint);
  if (!ec_results && !ec_checkpoint && results_time < checkpoint_time)
    VLN_WARN(
        results << " is older than " << checkpoint
                << ": it may come from an earlier checkpoint; decode again with vln_eval --run");
}

struct Row {
  std::string label;
  std::vector<std::string> sources;
  // split -> one Summary per source
  std::map<std::string, std::vector<vln::eval::Summary>> summaries;
};

// The results file of `source` for `split`: "{split}" replaced, or a run directory's
// results_<split>.json - the results of its selected checkpoint only (vln_eval --run names those
// of `last` or of other checkpoints differently and never writes another run's there).
std::string results_path(const std::string& source, const std::string& split) {
  auto pos = source.find("{split}");
  if (pos != std::string::npos) {
    std::string path = source;
    path.replace(pos, 7, split);
    return path;
  }
  const std::string path = source + "/results_" + split + ".json";
  if (!vln::io::exists(path))
    throw DataError(path, "", "",
                    "no results of the run's selected checkpoint for split '" + split +
                        "'; write them with vln_eval --run " + source + " --split " + split);
  warn_if_older_than_checkpoint(path, source + "/checkpoints/best_val_unseen.pt");
  return path;
}

double mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return s / static_cast<double>(v.size());
}
/// Sample standard deviation (n - 1), 0 for a single value.
double stddev(const std::vector<double>& v) {
  if (v.size() < 2) return 0.0;
  double m = mean(v), s = 0;
  for (double x : v) s += (x - m) * (x - m);
  return std::sqrt(s / static_cast<double>(v.size() - 1));
}

/// Half-width of the two-sided 95 % confidence interval of a mean of n >= 2 values (Student's t
/// with n - 1 degrees of freedom: seeds are few, so the normal 1.96 would be too narrow).
double ci95_half_width(const std::vector<double>& v) {
  const double n = static_cast<double>(v.size());
  const boost::math::students_t t(n - 1);
  return boost::math::quantile(boost::math::complement(t, 0.025)) * stddev(v) / std::sqrt(n);
}

enum class Spread { StandardDeviation, ConfidenceInterval };

/// "mean ± sd" or "mean [low, high]" (95 % CI of the mean); a single value alone.
std::string cell(const std::vector<double>& values, bool percent, bool signed_value,
                 Spread spread) {
  std::ostringstream os;
  double scale = percent ? 100.0 : 1.0;
  os << std::fixed << std::setprecision(percent ? 1 : 2);
  if (signed_value) os << std::showpos;
  const double m = mean(values);
  os << m * scale;
  if (values.size() < 2) return os.str();
  if (spread == Spread::StandardDeviation) {
    os << std::noshowpos << " ± " << stddev(values) * scale;
  } else {
    const double half = ci95_half_width(values);
    os << " [" << (m - half) * scale << ", " << (m + half) * scale << "]";
  }
  return os.str();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "vln_compare - score groups of results files and print a comparison table (markdown): "
      "mean ± sample standard deviation (or, with --spread ci95, the mean's 95 % confidence "
      "interval, Student's t) over the sources of each row, rates in percent, NE/TL in metres, "
      "and paired differences (per-source, in order) between two rows."};
  std::string data_dir = "data/synthetic_small", connectivity_dir,
              splits_text = "val_seen,val_unseen";
  std::string metrics_text = "ne,osr,sr,spl", out_file, title, spread_text = "sd";
  std::vector<std::string> row_specs, paired_specs;
  bool all_instructions = false;
  app.add_option("--data", data_dir, "dataset directory (R2R_<split>.json, connectivity/)")
      ->capture_default_str();
  app.add_option("--connectivity", connectivity_dir, "connectivity directory override");
  app.add_option("--splits", splits_text, "comma-separated splits")->capture_default_str();
  app.add_option("--metrics", metrics_text, "comma-separated: ne,osr,sr,spl,tl,ndtw,sdtw,cls")
      ->capture_default_str();
  app.add_option("--row", row_specs,
                 "LABEL=SOURCE[,SOURCE...]; SOURCE = run dir (results_<split>.json) or a path "
                 "with {split}")
      ->required();
  app.add_option("--paired", paired_specs,
                 "A:B adds a row 'B - A' with the mean ± std of per-source differences");
  app.add_option("--spread", spread_text,
                 "sd: mean ± sample standard deviation; ci95: mean [95 % confidence interval "
                 "of the mean] (Student's t, n - 1 degrees of freedom)")
      ->check(CLI::IsMember({"sd", "ci95"}))
      ->capture_default_str();
  app.add_flag("--all-instructions", all_instructions,
               "score every instruction of each split, not only <path_id>_0..2 as the official "
               "eval.py (as vln_eval --all-instructions)");
  app.add_option("--title", title, "heading printed above the table");
  app.add_option("--out", out_file, "also write the table to this file");
  return vln::tools::parse_and_run(app, argc, argv, "vln_compare", [&]() -> int {
    const Spread spread =
        spread_text == "ci95" ? Spread::ConfidenceInterval : Spread::StandardDeviation;
    std::vector<std::string> splits = split_list(splits_text, ',');
    std::vector<const Metric*> metrics;
    for (const auto& key : split_list(metrics_text, ',')) {
      const Metric* found = nullptr;
      for (const auto& m : all_metrics())
        if (m.key == key) found = &m;
      if (!found)
        throw DataError("--metrics", "", key,
                        "unknown metric; expected ne, osr, sr, spl, tl, ndtw, sdtw or cls");
      metrics.push_back(found);
    }
    std::vector<Row> rows;
    for (const auto& spec : row_specs) {
      auto eq = spec.find('=');
      if (eq == std::string::npos || eq == 0 || eq + 1 == spec.size())
        throw DataError("--row", "", spec, "expected LABEL=SOURCE[,SOURCE...]");
      rows.push_back(Row{spec.substr(0, eq), split_list(spec.substr(eq + 1), ','), {}});
    }

    vln::eval::EvalOptions options;
    options.instructions =
        all_instructions ? vln::eval::InstructionRule::kAll : vln::eval::InstructionRule::kOfficial;
    vln::data::Dataset dataset(data_dir, connectivity_dir);
    vln::graph::NavGraphSet graphs(dataset.connectivity_dir());
    for (const auto& split : splits) {
      vln::eval::Evaluator evaluator(graphs, dataset.load_episodes(split),
                                     dataset.split_path(split));
      for (auto& row : rows)
        for (const auto& source : row.sources) {
          std::string path = results_path(source, split);
          auto report = evaluator.evaluate(vln::eval::read_results(path), path, options);
          row.summaries[split].push_back(report.summary);
        }
    }

    std::ostringstream table;
    if (!title.empty()) table << "### " << title << "\n\n";
    table << "| agent | n |";
    for (const auto& split : splits)
      for (const auto* m : metrics) table << ' ' << split << ' ' << m->header << " |";
    table << "\n|---|---|";
    for (std::size_t i = 0; i < splits.size() * metrics.size(); ++i) table << "---|";
    table << '\n';
    auto values_of = [&](const Row& row, const std::string& split, const Metric& m) {
      std::vector<double> v;
      for (const auto& s : row.summaries.at(split)) v.push_back(m.get(s));
      return v;
    };
    for (const auto& row : rows) {
      table << "| " << row.label << " | " << row.sources.size() << " |";
      for (const auto& split : splits)
        for (const auto* m : metrics)
          table << ' ' << cell(values_of(row, split, *m), m->percent, false, spread) << " |";
      table << '\n';
    }
    for (const auto& spec : paired_specs) {
      auto colon = spec.find(':');
      const Row* a = nullptr;
      const Row* b = nullptr;
      for (const auto& row : rows) {
        if (colon != std::string::npos && row.label == spec.substr(0, colon)) a = &row;
        if (colon != std::string::npos && row.label == spec.substr(colon + 1)) b = &row;
      }
      if (!a || !b) throw DataError("--paired", "", spec, "expected A:B naming two --row labels");
      if (a->sources.size() != b->sources.size())
        throw DataError("--paired", "", spec, "rows have different numbers of sources");
      table << "| " << b->label << " − " << a->label << " (paired) | " << a->sources.size() << " |";
      for (const auto& split : splits)
        for (const auto* m : metrics) {
          auto va = values_of(*a, split, *m), vb = values_of(*b, split, *m);
          std::vector<double> diff;
          for (std::size_t i = 0; i < va.size(); ++i) diff.push_back(vb[i] - va[i]);
          table << ' ' << cell(diff, m->percent, true, spread) << " |";
        }
      table << '\n';
    }
    std::cout << table.str();
    if (!out_file.empty()) vln::io::write_file_atomic(out_file, table.str());
    return 0;
  });
}
