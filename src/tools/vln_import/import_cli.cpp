#include "import_cli.hpp"

#include <CLI/CLI.hpp>
#include <iostream>

#include "common/cli_main.hpp"
#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/interop/reference_import.hpp"

namespace vln::tools {

int run_vln_import(int argc, char** argv) {
  CLI::App app{
      "Import trained weights from a reference code base (files written by torch.save) into a "
      "vln run that vln_eval --run decodes (docs/import.md)."};
  vln::interop::ImportOptions options;
  std::string log_level = "info", probe_input;
  bool print_shapes = false;
  app.add_option("--from", options.from,
                 "seq2seq (FILE = ENC DEC state dicts), speaker_follower (FILE = the follower's "
                 "or the speaker's ENC DEC snapshots) or envdrop (FILE = the listener's or the "
                 "speaker's state_dict checkpoint); the recipe's agent.kind says which model");
  app.add_option("files", options.files, "The reference checkpoint file(s)");
  app.add_option("--vocab", options.vocabulary,
                 "The vocabulary the reference trained with (its train_vocab.txt, or the file "
                 "its build_vocab wrote): its line numbers are the word ids; the start token is "
                 "placed as --from's code base places it (docs/import.md). Required");
  app.add_option("--recipe", options.recipe_path,
                 "A vln recipe with the reference's architecture and sizes (recipes/*.json)");
  app.add_option("--set", options.overrides, "Override a recipe key (repeatable)");
  app.add_option("--out", options.out_dir, "The run directory to write (runs/NAME)");
  app.add_option("--probe-step", probe_input,
                 "Check an imported run (--out) against the reference's forward pass: print its "
                 "logits for the inputs in this JSON file: the first decoder step after encoding "
                 "an instruction (tokens and lengths, or instruction: a list of texts the run's "
                 "tokenizer encodes; seq2seq: prev_action, feature; follower: prev_action, "
                 "panorama, actions; envdrop: angle_input, views, candidates), or a speaker's "
                 "teacher-forced words after its route (speaker: panorama, actions, mask, words; "
                 "envdrop_speaker: candidates, views, lengths, words), or with \"decode\": true "
                 "its greedy instructions' tokens");
  app.add_flag("--print-shapes", print_shapes,
               "Print the reference tensors (names, shapes) the recipe's model needs, as JSON, "
               "and exit: what a conversion must torch.save");
  app.add_option("--log-level", log_level, "debug|info|warn|error|off");
  app.footer(
      "A missing, extra or mis-shaped tensor, or a recipe whose architecture the reference does "
      "not have, is an error naming it. Exit codes: 0 imported; 2 bad files, recipe or "
      "arguments; 1 internal error.");
  return parse_and_run(app, argc, argv, "vln_import", [&]() -> int {
    vln::log::set_level(vln::log::parse_level(log_level, "--log-level"));
    if (!probe_input.empty()) {
      std::cout << vln::interop::probe_run(options.out_dir, vln::io::read_json(probe_input)).dump()
                << "\n";
      return 0;
    }
    if (options.recipe_path.empty())
      throw vln::DataError("--recipe", "", "--recipe", "a recipe file is required");
    if (print_shapes) {
      std::cout << vln::interop::reference_shapes(options).dump(2) << "\n";
      return 0;
    }
    if (options.out_dir.empty())
      throw vln::DataError("--out", "", "--out", "a run directory is required");
    for (int i = 0; i < argc; ++i) options.command_line += (i ? " " : "") + std::string(argv[i]);
    vln::interop::import_reference(options);
    std::cout << "vln_import: wrote " << options.out_dir << "\n";
    return 0;
  });
}

}  // namespace vln::tools
