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
#include "vln/eval/statistics.hpp"
#include "vln/graph/nav_graph.hpp"

namespace {

using vln::DataError;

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

std::vector<const vln::eval::SummaryMetric*> parse_metrics(const std::string& text) {
  std::vector<const vln::eval::SummaryMetric*> out;
  for (const auto& key : split_list(text, ','))
    out.push_back(&vln::eval::summary_metric(key, "--metrics"));
  return out;
}

std::vector<Row> parse_rows(const std::vector<std::string>& specs) {
  std::vector<Row> rows;
  for (const auto& spec : specs) {
    auto eq = spec.find('=');
    if (eq == std::string::npos || eq == 0 || eq + 1 == spec.size())
      throw DataError("--row", "", spec, "expected LABEL=SOURCE[,SOURCE...]");
    rows.push_back(Row{spec.substr(0, eq), split_list(spec.substr(eq + 1), ',')});
  }
  return rows;
}

std::vector<std::pair<std::string, std::string>> parse_pairs(
    const std::vector<std::string>& specs) {
  std::vector<std::pair<std::string, std::string>> out;
  for (const auto& spec : specs) {
    const auto colon = spec.find(':');
    if (colon == std::string::npos)
      throw DataError("--paired", "", spec, "expected A:B naming two --row labels");
    out.emplace_back(spec.substr(0, colon), spec.substr(colon + 1));
  }
  return out;
}

// Every source of every row scored on every split, by vln::eval as vln_eval scores it.
std::vector<vln::eval::ComparisonRow> score_rows(const std::vector<Row>& rows,
                                                 const std::vector<std::string>& splits,
                                                 const vln::data::Dataset& dataset,
                                                 const vln::eval::EvalOptions& options) {
  std::vector<vln::eval::ComparisonRow> out;
  for (const auto& row : rows) out.push_back({row.label, row.sources.size(), {}});
  vln::graph::NavGraphSet graphs(dataset.connectivity_dir());
  for (const auto& split : splits) {
    vln::eval::Evaluator evaluator(graphs, dataset.load_episodes(split), dataset.split_path(split));
    for (std::size_t r = 0; r < rows.size(); ++r)
      for (const auto& source : rows[r].sources) {
        const std::string path = results_path(source, split);
        const auto report = evaluator.evaluate(vln::eval::read_results(path), path, options);
        out[r].summaries[split].push_back(report.summary);
      }
  }
  return out;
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
    const auto spread = spread_text == "ci95" ? vln::eval::Spread::kConfidenceInterval
                                              : vln::eval::Spread::kStandardDeviation;
    const auto splits = split_list(splits_text, ',');
    const auto metrics = parse_metrics(metrics_text);
    const auto rows = parse_rows(row_specs);
    const auto pairs = parse_pairs(paired_specs);
    vln::eval::EvalOptions options;
    options.instructions =
        all_instructions ? vln::eval::InstructionRule::kAll : vln::eval::InstructionRule::kOfficial;
    const vln::data::Dataset dataset(data_dir, connectivity_dir);
    const std::string table = vln::eval::comparison_table(
        score_rows(rows, splits, dataset, options), splits, metrics, pairs, spread, title);
    std::cout << table;
    if (!out_file.empty()) vln::io::write_file_atomic(out_file, table);
    return 0;
  });
}
