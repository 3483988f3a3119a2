// vln_import: convert a reference code base's trained weights (Seq2Seq, Speaker-Follower's
// follower, EnvDrop's listener; files written by torch.save) into a vln run that vln_eval --run
// decodes. See docs/import.md. Exit codes: 0 ok, 2 usage/data error, 1 internal error.
#include <CLI/CLI.hpp>
#include <functional>
#include <iostream>

#include "common/cli_main.hpp"
#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/models/seq2seq.hpp"
#include "vln/train/reference_import.hpp"
#include "vln/train/speaker_run.hpp"

namespace {

using nlohmann::json;

torch::Tensor tensor_of(const json& in, const char* key, torch::ScalarType type) {
  if (!in.contains(key)) throw vln::DataError("--probe-step", "", key, "missing");
  const auto& values = in[key];
  std::vector<std::int64_t> sizes;
  for (const json* at = &values; at->is_array(); at = &(*at)[0]) {
    sizes.push_back(static_cast<std::int64_t>(at->size()));
    if (at->empty()) break;
  }
  std::vector<double> flat;
  std::function<void(const json&)> walk = [&](const json& v) {
    if (v.is_array())
      for (const auto& x : v) walk(x);
    else
      flat.push_back(v.get<double>());
  };
  walk(values);
  return torch::tensor(flat, torch::kDouble).reshape(sizes).to(type);
}

// One Seq2Seq encoder pass and first decoder step in eval mode (no dropout) for the inputs in
// `input_path` ({"tokens": [[...]], "lengths": [...], "prev_action": [...], "feature":
// [[...]]}), printed as {"logits": [[...]]}: how the tests compare an import with the
// reference's forward pass.
int probe_step(const std::string& run_dir, const std::string& input_path) {
  auto run = vln::train::load_run(run_dir, "best");
  auto* model = dynamic_cast<vln::models::Seq2SeqModelImpl*>(run.agent->modules().at(0).module);
  if (!model) throw vln::DataError(run_dir, "", "--probe-step", "the run is not a seq2seq agent");
  model->eval();
  torch::NoGradGuard no_grad;
  const json in = vln::io::read_json(input_path);
  auto encoded = model->encoder->forward(tensor_of(in, "tokens", torch::kLong),
                                         tensor_of(in, "lengths", torch::kLong));
  auto out = model->decoder->forward(tensor_of(in, "prev_action", torch::kLong),
                                     tensor_of(in, "feature", torch::kFloat), encoded.h0,
                                     encoded.c0, encoded);
  auto logits = out.logits.to(torch::kDouble).contiguous();
  json rows = json::array();
  for (std::int64_t i = 0; i < logits.size(0); ++i) {
    json row = json::array();
    for (std::int64_t j = 0; j < logits.size(1); ++j) row.push_back(logits[i][j].item<double>());
    rows.push_back(row);
  }
  std::cout << json{{"logits", rows}}.dump() << "\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "Import trained weights from a reference code base (files written by torch.save) into a "
      "vln run that vln_eval --run decodes (docs/import.md)."};
  vln::train::ImportOptions options;
  std::string log_level = "info", probe_input;
  bool print_shapes = false;
  app.add_option("--from", options.from,
                 "seq2seq (FILE = ENC DEC state dicts), speaker_follower (FILE = the follower's "
                 "ENC DEC snapshots) or envdrop (FILE = one state_dict checkpoint)");
  app.add_option("files", options.files, "The reference checkpoint file(s)");
  app.add_option("--recipe", options.recipe_path,
                 "A vln recipe with the reference's architecture and sizes (recipes/*.json)");
  app.add_option("--set", options.overrides, "Override a recipe key (repeatable)");
  app.add_option("--out", options.out_dir, "The run directory to write (runs/NAME)");
  app.add_option("--probe-step", probe_input,
                 "Check an imported seq2seq run (--out): print its first decoder step's logits "
                 "for the inputs in this JSON file (tokens, lengths, prev_action, feature)");
  app.add_flag("--print-shapes", print_shapes,
               "Print the reference tensors (names, shapes) the recipe's model needs, as JSON, "
               "and exit: what a conversion must torch.save");
  app.add_option("--log-level", log_level, "debug|info|warn|error|off");
  app.footer(
      "A missing, extra or mis-shaped tensor, or a recipe whose architecture the reference does "
      "not have, is an error naming it. Exit codes: 0 imported; 2 bad files, recipe or "
      "arguments; 1 internal error.");
  return vln::tools::parse_and_run(app, argc, argv, "vln_import", [&]() -> int {
    vln::log::set_level(vln::log::parse_level(log_level, "--log-level"));
    if (!probe_input.empty()) return probe_step(options.out_dir, probe_input);
    if (options.recipe_path.empty())
      throw vln::DataError("--recipe", "", "--recipe", "a recipe file is required");
    if (print_shapes) {
      std::cout << vln::train::reference_shapes(options).dump(2) << "\n";
      return 0;
    }
    if (options.out_dir.empty())
      throw vln::DataError("--out", "", "--out", "a run directory is required");
    for (int i = 0; i < argc; ++i) options.command_line += (i ? " " : "") + std::string(argv[i]);
    vln::train::import_reference(options);
    std::cout << "vln_import: wrote " << options.out_dir << "\n";
    return 0;
  });
}
