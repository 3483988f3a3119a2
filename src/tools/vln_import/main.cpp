// vln_import: convert a reference code base's trained weights (Seq2Seq, Speaker-Follower's
// follower and speaker, EnvDrop's listener and speaker; files written by torch.save) into a vln run
// that vln_eval --run decodes. See docs/import.md. Exit codes: 0 ok, 2 usage/data error, 1 internal
// error.
#include <CLI/CLI.hpp>
#include <functional>
#include <iostream>

#include "common/cli_main.hpp"
#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/models/envdrop.hpp"
#include "vln/models/envdrop_speaker.hpp"
#include "vln/models/seq2seq.hpp"
#include "vln/models/speaker.hpp"
#include "vln/models/speaker_follower.hpp"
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

// A tensor of any rank as nested JSON arrays.
json nested(const torch::Tensor& t) {
  if (t.dim() == 0) return t.item<double>();
  json out = json::array();
  for (std::int64_t i = 0; i < t.size(0); ++i) out.push_back(nested(t[i]));
  return out;
}

// Seq2Seq: one encoder pass and the first decoder step for {"tokens", "lengths", "prev_action",
// "feature"}.
torch::Tensor seq2seq_probe(vln::models::Seq2SeqModelImpl& model, const json& in) {
  auto encoded = model.encoder->forward(tensor_of(in, "tokens", torch::kLong),
                                        tensor_of(in, "lengths", torch::kLong));
  return model.decoder
      ->forward(tensor_of(in, "prev_action", torch::kLong), tensor_of(in, "feature", torch::kFloat),
                encoded.h0, encoded.c0, encoded)
      .logits;
}

// Speaker-Follower's follower: the instruction {"tokens", "lengths"} encoded, then the first
// decoder step for {"prev_action" [B,E], "panorama" [B,36,E], "actions" [B,K,E]}: logits [B,K].
torch::Tensor follower_probe(vln::models::FollowerModelImpl& model, const json& in) {
  auto encoded = model.encoder->forward(tensor_of(in, "tokens", torch::kLong),
                                        tensor_of(in, "lengths", torch::kLong));
  auto actions = tensor_of(in, "actions", torch::kFloat);
  auto padding = torch::zeros({actions.size(0), actions.size(1)}, torch::kBool);
  return model.decoder
      ->forward(tensor_of(in, "prev_action", torch::kFloat),
                tensor_of(in, "panorama", torch::kFloat), actions, padding, encoded.h0, encoded.c0,
                encoded)
      .logits;
}

// EnvDrop's listener: the instruction {"tokens", "lengths"} encoded, then the first decoder step
// for {"angle_input" [B,128], "views" [B,36,R], "candidates" [B,K,R]}: logits [B,K].
torch::Tensor envdrop_probe(vln::models::EnvDropListenerImpl& model, const json& in) {
  auto encoded = model.encoder->forward(tensor_of(in, "tokens", torch::kLong),
                                        tensor_of(in, "lengths", torch::kLong));
  auto candidates = tensor_of(in, "candidates", torch::kFloat);
  auto padding = torch::zeros({candidates.size(0), candidates.size(1)}, torch::kBool);
  return model.decoder
      ->forward(tensor_of(in, "angle_input", torch::kFloat), tensor_of(in, "views", torch::kFloat),
                candidates, padding, encoded.h0, encoded.c0, encoded)
      .logits;
}

// Speaker-Follower's speaker: the route {"panorama" [B,T,36,E], "actions" [B,T,E], "mask"
// [B,T]} encoded, then the words {"words" [B,L]} read teacher-forced: logits [B,L,vocab].
torch::Tensor speaker_probe(vln::models::SpeakerModelImpl& model, const json& in) {
  vln::models::RouteInputs route;
  route.panorama = tensor_of(in, "panorama", torch::kFloat);
  route.actions = tensor_of(in, "actions", torch::kFloat);
  route.mask = tensor_of(in, "mask", torch::kLong).to(torch::kBool);
  return model.decoder->teacher_forced(tensor_of(in, "words", torch::kLong),
                                       model.encoder->forward(route));
}

// EnvDrop's speaker: {"candidates" [B,T,R], "views" [B,T,36,R], "lengths" [B]}, then the words
// {"words" [B,L]} from a zero state: logits [B,L,vocab].
torch::Tensor envdrop_speaker_probe(vln::models::EnvDropSpeakerModelImpl& model, const json& in) {
  vln::models::SpeakerRoute route;
  route.candidates = tensor_of(in, "candidates", torch::kFloat);
  route.views = tensor_of(in, "views", torch::kFloat);
  route.lengths = tensor_of(in, "lengths", torch::kLong);
  return model.decoder->forward(tensor_of(in, "words", torch::kLong), model.encoder->forward(route))
      .logits;
}

// The imported run's model in eval mode (no dropout) on the inputs in `input_path`, printed as
// {"logits": [...]}: how the tests compare an import with the reference's forward pass.
int probe_step(const std::string& run_dir, const std::string& input_path) {
  auto run = vln::train::load_run(run_dir, "best");
  torch::nn::Module* module = run.agent->modules().at(0).module;
  module->eval();
  torch::NoGradGuard no_grad;
  const json in = vln::io::read_json(input_path);
  torch::Tensor logits;
  if (auto* seq2seq = dynamic_cast<vln::models::Seq2SeqModelImpl*>(module))
    logits = seq2seq_probe(*seq2seq, in);
  else if (auto* follower = dynamic_cast<vln::models::FollowerModelImpl*>(module))
    logits = follower_probe(*follower, in);
  else if (auto* listener = dynamic_cast<vln::models::EnvDropListenerImpl*>(module))
    logits = envdrop_probe(*listener, in);
  else if (auto* speaker = dynamic_cast<vln::models::SpeakerModelImpl*>(module))
    logits = speaker_probe(*speaker, in);
  else if (auto* envdrop = dynamic_cast<vln::models::EnvDropSpeakerModelImpl*>(module))
    logits = envdrop_speaker_probe(*envdrop, in);
  else
    throw vln::DataError(run_dir, "", "--probe-step",
                         "the run's model is none that vln_import imports");
  std::cout << json{{"logits", nested(logits.to(torch::kDouble).contiguous())}}.dump() << "\n";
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
                 "or the speaker's ENC DEC snapshots) or envdrop (FILE = the listener's or the "
                 "speaker's state_dict checkpoint); the recipe's agent.kind says which model");
  app.add_option("files", options.files, "The reference checkpoint file(s)");
  app.add_option("--recipe", options.recipe_path,
                 "A vln recipe with the reference's architecture and sizes (recipes/*.json)");
  app.add_option("--set", options.overrides, "Override a recipe key (repeatable)");
  app.add_option("--out", options.out_dir, "The run directory to write (runs/NAME)");
  app.add_option("--probe-step", probe_input,
                 "Check an imported run (--out) against the reference's forward pass: print its "
                 "logits for the inputs in this JSON file: the first decoder step after encoding "
                 "tokens, lengths (seq2seq: prev_action, feature; follower: prev_action, "
                 "panorama, actions; envdrop: angle_input, views, candidates), or a speaker's "
                 "teacher-forced words after its route (speaker: panorama, actions, mask, words; "
                 "envdrop_speaker: candidates, views, lengths, words)");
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
