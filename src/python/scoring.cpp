// vln.score_results: the scoring path of `vln_eval --results FILE --json` (src/tools/vln_eval/
// eval_cli.cpp), returning its JSON report as a dict.
#include <pybind11/stl.h>

#include <memory>
#include <string>

#include "bindings.hpp"
#include "vln/core/error.hpp"
#include "vln/data/dataset.hpp"
#include "vln/eval/metrics.hpp"
#include "vln/eval/report.hpp"
#include "vln/eval/results.hpp"
#include "vln/graph/nav_graph.hpp"

namespace vln::python {

namespace {

// A path (str or os.PathLike) is read as vln_eval reads --results; a list of
// {"instr_id", "trajectory"} dicts is checked by the same parser, named "<results>".
std::vector<eval::AgentResult> read_results(const py::handle& results, std::string& source) {
  if (py::isinstance<py::str>(results) || py::hasattr(results, "__fspath__")) {
    source = py::module_::import("os").attr("fspath")(results).cast<std::string>();
    return eval::read_results(source);
  }
  source = "<results>";
  return eval::parse_results(python_to_json(results).dump(), source);
}

py::object score_results(const py::handle& results, const std::string& split,
                         const std::string& data_dir, const std::string& connectivity_dir,
                         bool all_instructions, bool allow_jumps, bool per_episode) {
  std::string source;
  std::vector<eval::AgentResult> parsed = read_results(results, source);
  std::string report_json;
  {
    py::gil_scoped_release release;  // scoring runs on worker threads; Python may go on
    data::Dataset dataset(data_dir, connectivity_dir);
    const std::string split_path = dataset.split_path(split);
    std::vector<data::Episode> episodes = dataset.load_episodes(split);
    const graph::NavGraphSet graphs(dataset.connectivity_dir());
    for (const auto& e : episodes) graphs.scan_for(e.scan, split_path, e.instr_id);
    bool has_goals = false;
    for (const auto& e : episodes) has_goals = has_goals || e.path.size() >= 2;
    if (!has_goals)
      throw DataError(
          split_path, "", "path",
          "split '" + split + "' has no goal viewpoints (like R2R test) and cannot be scored");
    const eval::Evaluator evaluator(graphs, std::move(episodes), split_path);
    eval::EvalOptions options;
    options.require_edges = !allow_jumps;
    options.instructions =
        all_instructions ? eval::InstructionRule::kAll : eval::InstructionRule::kOfficial;
    report_json = eval::format_json(evaluator.evaluate(parsed, source, options), per_episode);
  }
  // The report's own JSON rendering (shortest round-trip numbers), so the dict is exactly what
  // vln_eval --json prints.
  return json_to_python(nlohmann::ordered_json::parse(report_json));
}

}  // namespace

void bind_scoring(py::module_& m) {
  m.def("score_results", &score_results, py::arg("results"), py::arg("split") = "val_unseen",
        py::arg("data") = "data/synthetic_small", py::arg("connectivity") = "",
        py::arg("all_instructions") = false, py::arg("allow_jumps") = false,
        py::arg("per_episode") = true,
        "Score an R2R results file (a path, or a list of {'instr_id', 'trajectory'} dicts) on "
        "split `split` of dataset `data` exactly as `vln_eval --results FILE --json` does; "
        "returns its report as a dict: split, episodes, extra_ids, duplicate_ids, instructions, "
        "unscored_instructions, summary {nav_error, oracle_error, steps, lengths, success_rate, "
        "oracle_rate, spl, ndtw, sdtw, cls} and per_episode (unless per_episode=False). "
        "connectivity: the graphs' directory ('' = the dataset's); all_instructions and "
        "allow_jumps as vln_eval's --all-instructions and --allow-jumps. Bad input raises "
        "vln.DataError.");
}

}  // namespace vln::python
