#include "vln/train/reference_import.hpp"

#include <algorithm>
#include <filesystem>
#include <map>
#include <set>
#include <sstream>

#include "vln/agents/agent.hpp"
#include "vln/agents/recipe.hpp"
#include "vln/agents/workspace.hpp"
#include "vln/core/error.hpp"
#include "vln/core/hash.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/train/checkpoint.hpp"
#include "vln/train/provenance.hpp"
#include "vln/train/runtime.hpp"
#include "vln/train/torch_pickle.hpp"

namespace vln::train {

using nlohmann::json;

namespace {

// A reference tensor: the file it came from and its name there ("<part>.<name>" for EnvDrop's
// one checkpoint, whose parts are 'encoder', 'decoder', 'critic').
struct ReferenceTensor {
  std::string file, name;
  torch::Tensor value;
};
using ReferenceTensors = std::map<std::string, ReferenceTensor>;  // keyed "<part>.<name>"

// One row of a name mapping: our parameter (inside the agent's module "model") <- reference.
struct NameMap {
  std::string ours, reference;
};

void add_lstm(std::vector<NameMap>& out, const std::string& ours, const std::string& reference,
              const std::string& suffix) {
  for (const char* w : {"weight_ih", "weight_hh", "bias_ih", "bias_hh"})
    out.push_back({ours + "." + w, reference + "." + w + suffix});
}

void add_linear(std::vector<NameMap>& out, const std::string& ours, const std::string& reference,
                bool bias = true) {
  out.push_back({ours + ".weight", reference + ".weight"});
  if (bias) out.push_back({ours + ".bias", reference + ".bias"});
}

// MatterSim's EncoderLSTM (and Speaker-Follower's, unidirectional): embedding, nn.LSTM "lstm"
// (layer 0), encoder2decoder.
std::vector<NameMap> unidirectional_encoder() {
  std::vector<NameMap> m = {{"encoder.embedding.weight", "encoder.embedding.weight"}};
  add_lstm(m, "encoder.lstm", "encoder.lstm", "_l0");
  add_linear(m, "encoder.encoder2decoder", "encoder.encoder2decoder");
  return m;
}

// MatterSim's AttnDecoderLSTM: action embedding, LSTMCell, SoftDotAttention (no biases),
// decoder2action.
std::vector<NameMap> seq2seq_names() {
  auto m = unidirectional_encoder();
  m.push_back({"decoder.action_embedding.weight", "decoder.embedding.weight"});
  add_lstm(m, "decoder.lstm", "decoder.lstm", "");
  add_linear(m, "decoder.attention.linear_in", "decoder.attention_layer.linear_in", false);
  add_linear(m, "decoder.attention.linear_out", "decoder.attention_layer.linear_out", false);
  add_linear(m, "decoder.decoder2action", "decoder.decoder2action");
  return m;
}

// Speaker-Follower's panoramic AttnDecoderLSTM: VisualSoftDotAttention, LSTMCell,
// SoftDotAttention, EltwiseProdScoring (u_begin is a constant, not in the state dict).
std::vector<NameMap> follower_names() {
  auto m = unidirectional_encoder();
  add_linear(m, "decoder.visual_attention.linear_in_h",
             "decoder.visual_attention_layer.linear_in_h");
  add_linear(m, "decoder.visual_attention.linear_in_v",
             "decoder.visual_attention_layer.linear_in_v");
  add_lstm(m, "decoder.lstm", "decoder.lstm", "");
  add_linear(m, "decoder.text_attention.linear_in", "decoder.attention_layer.linear_in", false);
  add_linear(m, "decoder.text_attention.linear_out", "decoder.attention_layer.linear_out", false);
  for (const char* layer : {"linear_in_h", "linear_in_a", "linear_out"})
    add_linear(m, std::string("decoder.scoring.") + layer,
               std::string("decoder.decoder2action.") + layer);
  return m;
}

// EnvDrop's listener: bidirectional encoder (layer 0 and its _reverse), the decoder's angle
// embedding (Sequential: Linear, Tanh), the three SoftDotAttentions, and the critic's
// Sequential (Linear, ReLU, Dropout, Linear).
std::vector<NameMap> envdrop_names() {
  std::vector<NameMap> m = {{"encoder.embedding.weight", "encoder.embedding.weight"}};
  add_lstm(m, "encoder.lstm_forward", "encoder.lstm", "_l0");
  add_lstm(m, "encoder.lstm_backward", "encoder.lstm", "_l0_reverse");
  add_linear(m, "encoder.encoder2decoder", "encoder.encoder2decoder");
  add_linear(m, "decoder.action_in", "decoder.embedding.0");
  add_linear(m, "decoder.view_attention.linear_in", "decoder.feat_att_layer.linear_in", false);
  add_lstm(m, "decoder.lstm", "decoder.lstm", "");
  add_linear(m, "decoder.text_attention.linear_in", "decoder.attention_layer.linear_in", false);
  add_linear(m, "decoder.text_attention.linear_out", "decoder.attention_layer.linear_out", false);
  add_linear(m, "decoder.candidate_scoring.linear_in", "decoder.candidate_att_layer.linear_in",
             false);
  add_linear(m, "critic.hidden_layer", "critic.state2value.0");
  add_linear(m, "critic.value_layer", "critic.state2value.3");
  return m;
}

// nn.LSTM layer 0 (LibTorch's LSTM names it as PyTorch does) <- the reference's nn.LSTM layer 0 or
// its reverse direction (`suffix` "" or "_reverse").
void add_lstm_layer(std::vector<NameMap>& out, const std::string& ours,
                    const std::string& reference, const std::string& suffix) {
  for (const char* w : {"weight_ih", "weight_hh", "bias_ih", "bias_hh"})
    out.push_back({ours + "." + w + "_l0", reference + "." + w + "_l0" + suffix});
}

// Speaker-Follower's speaker (model.py SpeakerEncoderLSTM, SpeakerDecoderLSTM): per route step
// a VisualSoftDotAttention over the panorama and an LSTMCell, encoder2decoder; the decoder's
// embedding, LSTMCell, SoftDotAttention and decoder2action (onto the vocabulary).
std::vector<NameMap> sf_speaker_names() {
  std::vector<NameMap> m;
  add_linear(m, "encoder.visual_attention.linear_in_h",
             "encoder.visual_attention_layer.linear_in_h");
  add_linear(m, "encoder.visual_attention.linear_in_v",
             "encoder.visual_attention_layer.linear_in_v");
  add_lstm(m, "encoder.lstm", "encoder.lstm", "");
  add_linear(m, "encoder.encoder2decoder", "encoder.encoder2decoder");
  m.push_back({"decoder.embedding.weight", "decoder.embedding.weight"});
  add_lstm(m, "decoder.lstm", "decoder.lstm", "");
  add_linear(m, "decoder.attention.linear_in", "decoder.attention_layer.linear_in", false);
  add_linear(m, "decoder.attention.linear_out", "decoder.attention_layer.linear_out", false);
  add_linear(m, "decoder.projection", "decoder.decoder2action");
  return m;
}

// EnvDrop's speaker (model.py SpeakerEncoder, SpeakerDecoder): a bidirectional nn.LSTM over the
// route's candidate features, SoftDotAttention over the views, a second bidirectional nn.LSTM;
// the decoder's embedding, nn.LSTM, SoftDotAttention and projection.
std::vector<NameMap> envdrop_speaker_names() {
  std::vector<NameMap> m;
  add_lstm_layer(m, "encoder.lstm_forward", "encoder.lstm", "");
  add_lstm_layer(m, "encoder.lstm_backward", "encoder.lstm", "_reverse");
  add_linear(m, "encoder.view_attention.linear_in", "encoder.attention_layer.linear_in", false);
  add_linear(m, "encoder.view_attention.linear_out", "encoder.attention_layer.linear_out", false);
  add_lstm_layer(m, "encoder.post_lstm_forward", "encoder.post_lstm", "");
  add_lstm_layer(m, "encoder.post_lstm_backward", "encoder.post_lstm", "_reverse");
  m.push_back({"decoder.embedding.weight", "decoder.embedding.weight"});
  add_lstm_layer(m, "decoder.lstm", "decoder.lstm", "");
  add_linear(m, "decoder.attention.linear_in", "decoder.attention_layer.linear_in", false);
  add_linear(m, "decoder.attention.linear_out", "decoder.attention_layer.linear_out", false);
  add_linear(m, "decoder.projection", "decoder.projection");
  return m;
}

// Reference tensors that exist but take no part in the forward pass (EnvDrop's view and
// candidate attentions return the weighted features / scores, never their output layer).
// EnvDrop's speaker decoder also carries baseline_projection (Linear, ReLU, Dropout, Linear),
// which its decoder's forward never calls.
std::set<std::string> unused_reference_names(const std::string& kind) {
  if (kind == "envdrop")
    return {"decoder.feat_att_layer.linear_out.weight",
            "decoder.candidate_att_layer.linear_out.weight"};
  if (kind == "envdrop_speaker")
    return {"decoder.baseline_projection.0.weight", "decoder.baseline_projection.0.bias",
            "decoder.baseline_projection.3.weight", "decoder.baseline_projection.3.bias"};
  return {};
}

// The agent kinds each reference code base's checkpoints can be imported into.
std::vector<std::string> importable_kinds(const std::string& from) {
  if (from == "seq2seq") return {"seq2seq"};
  if (from == "speaker_follower") return {"follower", "speaker"};
  return {"envdrop", "envdrop_speaker"};
}

// The parts of EnvDrop's state_dict checkpoint: the listener's or the speaker's.
std::vector<std::string> envdrop_parts(const std::string& kind) {
  if (kind == "envdrop_speaker") return {"encoder", "decoder"};
  return {"encoder", "decoder", "critic"};
}

void add_part(ReferenceTensors& out, const std::string& file, const std::string& part,
              const PyRef& state_dict, const std::string& field) {
  for (auto& [name, value] : tensor_dict(state_dict, file, field))
    out[part + "." + name] = {file, field.empty() ? name : field + "." + name, value};
}

// ENC DEC state dicts (Seq2Seq, Speaker-Follower) or one EnvDrop checkpoint.
ReferenceTensors read_reference(const ImportOptions& options, const std::string& kind,
                                std::int64_t& iteration) {
  ReferenceTensors out;
  if (options.from != "envdrop") {
    if (options.files.size() != 2)
      throw DataError("--from " + options.from, "", "FILE",
                      "expected two files, the encoder's and the decoder's state dicts, got " +
                          std::to_string(options.files.size()));
    add_part(out, options.files[0], "encoder", read_torch_save(options.files[0]), "");
    add_part(out, options.files[1], "decoder", read_torch_save(options.files[1]), "");
    return out;
  }
  if (options.files.size() != 1)
    throw DataError("--from envdrop", "", "FILE",
                    "expected one state_dict checkpoint, got " +
                        std::to_string(options.files.size()) + " files");
  const auto& file = options.files[0];
  auto root = read_torch_save(file);
  const std::vector<std::string> parts = envdrop_parts(kind);
  std::string listed;
  for (const auto& part : parts) listed += (listed.empty() ? "" : ", ") + part;
  for (const auto& part : parts) {
    auto entry = dict_item(root, part);
    if (!entry)
      throw DataError(file, "", part,
                      "missing: EnvDrop's " +
                          std::string(kind == "envdrop" ? "listener" : "speaker") +
                          " checkpoint has " + listed);
    if (auto epoch = dict_item(entry, "epoch"); epoch && epoch->kind == PyObject::Kind::kInt)
      iteration = epoch->integer;
    add_part(out, file, part, dict_item(entry, "state_dict"), part + ".state_dict");
  }
  return out;
}

// Our parameter `name`; one the recipe's model lacks -> DataError naming the recipe.
torch::Tensor& our_parameter(torch::OrderedDict<std::string, torch::Tensor>& ours,
                             const std::string& name, const ImportOptions& options) {
  if (auto* found = ours.find(name)) return *found;
  throw DataError(options.recipe_path, "", "model",
                  "the reference " + options.from + " has a parameter for our '" + name +
                      "', which the recipe's model lacks: its architecture differs");
}

std::string shape(const torch::Tensor& t) {
  std::ostringstream out;
  out << t.sizes();
  return out.str();
}

// Checks that every architecture detail the mapping assumes holds for the recipe's model.
void check_architecture(const ImportOptions& options, agents::Agent& agent,
                        const std::vector<NameMap>& names) {
  const auto& recipe = options.recipe_path;
  if (agent.modules().size() != 1)
    throw DataError(recipe, "", "causal.enabled",
                    "the reference " + options.from +
                        " has no Causal Understanding Module: import with causal.enabled false");
  std::set<std::string> mapped;
  for (const auto& n : names) mapped.insert(n.ours);
  for (const auto& p : agent.modules()[0].module->named_parameters())
    if (!mapped.count(p.key()))
      throw DataError(recipe, "", "model",
                      "our parameter '" + p.key() + "' has no counterpart in the reference " +
                          options.from +
                          ": the recipe's architecture differs from the "
                          "reference's (e.g. model.visual_projection)");
}

void copy_tensors(const ImportOptions& options, const std::string& kind, agents::Agent& agent,
                  const std::vector<NameMap>& names, const ReferenceTensors& reference) {
  auto ours = agent.modules()[0].module->named_parameters();
  std::set<std::string> used = unused_reference_names(kind);
  torch::NoGradGuard no_grad;
  for (const auto& n : names) {
    auto it = reference.find(n.reference);
    if (it == reference.end()) {
      const auto part = n.reference.substr(0, n.reference.find('.'));
      const auto& file =
          options.from == "envdrop" ? options.files[0] : options.files[part == "encoder" ? 0 : 1];
      throw DataError(file, "", n.reference,
                      "missing: the reference " + options.from + " state dict must hold it (our " +
                          n.ours + ")");
    }
    auto& param = our_parameter(ours, n.ours, options);
    const auto& value = it->second.value;
    if (value.sizes() != param.sizes())
      throw DataError(it->second.file, "", it->second.name,
                      "shape " + shape(value) + ", the recipe's model expects " + shape(param) +
                          " (our " + n.ours + "): check the recipe's sizes and vocabulary");
    if (!value.is_floating_point())
      throw DataError(it->second.file, "", it->second.name, "expected a floating-point tensor");
    param.copy_(value.to(param.dtype()));
    used.insert(n.reference);
  }
  for (const auto& [key, tensor] : reference)
    if (!used.count(key))
      throw DataError(tensor.file, "", tensor.name,
                      "unexpected tensor: the reference " + options.from +
                          " model that vln imports has no such parameter");
}

json import_record(const ImportOptions& options) {
  json files = json::array();
  for (const auto& f : options.files)
    files.push_back({{"file", f}, {"xxh64", hash::to_hex(hash::file_hash(f))}});
  return {{"from", options.from}, {"files", files}};
}

void write_run(const ImportOptions& options, const agents::Workspace& ws, agents::Agent& agent,
               std::int64_t iteration) {
  const auto& recipe = ws.recipe;
  const std::string dir = options.out_dir;
  std::filesystem::create_directories(dir + "/checkpoints");
  io::write_file_atomic(dir + "/recipe.json", recipe.resolved.dump(2) + "\n");
  ws.tokenizer->save(dir + "/" + agents::tokenizer_file_name(recipe.tokenizer_kind));
  json run = run_origin(ws, agent, options.command_line);
  run["imported"] = import_record(options);
  io::write_file_atomic(dir + "/run.json", run.dump(2) + "\n");
  CheckpointState state;
  state.iteration = iteration;
  state.signature = agent.signature();
  state.trainer = {{"imported", import_record(options)}};
  state.recipe = recipe.resolved;
  for (const char* name : {"last.pt", "best_val_unseen.pt"})
    save_checkpoint(dir + "/checkpoints/" + name, agent.modules(), agent.optimizers(), state);
}

}  // namespace

const std::vector<std::string>& reference_sources() {
  static const std::vector<std::string> sources = {"seq2seq", "speaker_follower", "envdrop"};
  return sources;
}

namespace {
agents::Recipe import_recipe(const ImportOptions& options) {
  const auto& sources = reference_sources();
  if (std::find(sources.begin(), sources.end(), options.from) == sources.end())
    throw DataError("--from", "", "--from",
                    "expected seq2seq, speaker_follower or envdrop, got '" + options.from + "'");
  auto recipe = agents::load_recipe(options.recipe_path, options.overrides);
  const std::vector<std::string> kinds = importable_kinds(options.from);
  if (std::find(kinds.begin(), kinds.end(), recipe.agent_kind) == kinds.end())
    throw DataError(options.recipe_path, "", "agent.kind",
                    "expected " + kinds[0] + (kinds.size() > 1 ? " or " + kinds[1] : "") +
                        " for --from " + options.from + ", got " + recipe.agent_kind);
  configure_runtime(recipe.threads);
  return recipe;
}

std::vector<NameMap> names_of(const std::string& kind) {
  if (kind == "seq2seq") return seq2seq_names();
  if (kind == "envdrop") return envdrop_names();
  if (kind == "envdrop_speaker") return envdrop_speaker_names();
  if (kind == "speaker") return sf_speaker_names();
  return follower_names();
}
}  // namespace

json reference_shapes(const ImportOptions& options) {
  const auto recipe = import_recipe(options);
  agents::Workspace ws(recipe);
  auto agent = agents::make_agent(ws, parse_device(recipe));
  const auto names = names_of(recipe.agent_kind);
  check_architecture(options, *agent, names);
  auto ours = agent->modules()[0].module->named_parameters();
  json out = json::object();
  for (const auto& n : names) {
    const auto dot = n.reference.find('.');
    out[n.reference.substr(0, dot)][n.reference.substr(dot + 1)] =
        our_parameter(ours, n.ours, options).sizes().vec();
  }
  return out;
}

void import_reference(const ImportOptions& options) {
  if (io::exists(options.out_dir + "/checkpoints/last.pt"))
    throw DataError(options.out_dir, "", "--out", "already holds a run; choose another --out");
  const auto recipe = import_recipe(options);
  std::int64_t iteration = 0;
  const auto reference = read_reference(options, recipe.agent_kind, iteration);
  agents::Workspace ws(recipe);
  auto agent = agents::make_agent(ws, parse_device(recipe));
  const auto names = names_of(recipe.agent_kind);
  check_architecture(options, *agent, names);
  copy_tensors(options, recipe.agent_kind, *agent, names, reference);
  write_run(options, ws, *agent, iteration);
  VLN_INFO("imported " << reference.size() << " reference tensors into " << options.out_dir);
}

}  // namespace vln::train
