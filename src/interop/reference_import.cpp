#include "vln/interop/reference_import.hpp"

#include <algorithm>
#include <filesystem>
#include <map>
#include <memory>
#include <set>
#include <sstream>

#include "vln/agents/agent.hpp"
#include "vln/agents/registry.hpp"
#include "vln/agents/workspace.hpp"
#include "vln/core/error.hpp"
#include "vln/core/hash.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/interop/torch_pickle.hpp"
#include "vln/recipe/recipe.hpp"
#include "vln/train/checkpoint.hpp"
#include "vln/train/provenance.hpp"
#include "vln/train/run_dir.hpp"
#include "vln/train/runtime.hpp"

namespace vln::interop {

using train::CheckpointState;
using train::configure_runtime;
using train::load_run;
using train::LoadedRun;
using train::parse_device;
using train::run_origin;
using train::save_checkpoint;

using nlohmann::json;

namespace {

// A reference tensor: the file it came from and its name there ("<part>.<name>" for EnvDrop's
// one checkpoint, whose parts are 'encoder', 'decoder', 'critic').
struct ReferenceTensor {
  std::string file, name;
  torch::Tensor value;
};
using ReferenceTensors = std::map<std::string, ReferenceTensor>;  // keyed "<part>.<name>"

void add_part(ReferenceTensors& out, const std::string& file, const std::string& part,
              PyRef state_dict, const std::string& field) {
  for (auto& [name, value] : tensor_dict(state_dict, file, field))
    out[part + "." + name] = {file, field.empty() ? name : field + "." + name, value};
}

std::string listed(const std::vector<std::string>& names) {
  std::string out;
  for (const auto& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}

// One state dict per file (Seq2Seq, Speaker-Follower: ENC DEC) or one checkpoint of parts
// (EnvDrop), as the agent's layout says.
ReferenceTensors read_reference(const ImportOptions& options, const agents::ReferenceLayout& layout,
                                std::int64_t& iteration) {
  ReferenceTensors out;
  const auto& parts = layout.parts;
  if (!layout.one_checkpoint) {
    if (options.files.size() != parts.size())
      throw DataError("--from " + options.from, "", "FILE",
                      "expected " + std::to_string(parts.size()) + " files, the " + listed(parts) +
                          " state dicts, got " + std::to_string(options.files.size()));
    for (std::size_t i = 0; i < parts.size(); ++i)
      add_part(out, options.files[i], parts[i], read_torch_save(options.files[i]).root(), "");
    return out;
  }
  if (options.files.size() != 1)
    throw DataError("--from " + options.from, "", "FILE",
                    "expected one state_dict checkpoint, got " +
                        std::to_string(options.files.size()) + " files");
  const auto& file = options.files[0];
  const auto saved = read_torch_save(file);
  for (const auto& part : parts) {
    auto entry = dict_item(saved.root(), part);
    if (!entry)
      throw DataError(file, "", part, "missing: the checkpoint must hold " + listed(parts));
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
                        agents::ReferenceWeights& weights, const agents::ReferenceLayout& layout) {
  const auto& recipe = options.recipe_path;
  if (agent.modules().size() != 1)
    throw DataError(recipe, "", "causal.enabled",
                    "the reference " + options.from +
                        " has no Causal Understanding Module: import with causal.enabled false");
  std::set<std::string> mapped;
  for (const auto& n : layout.names) mapped.insert(n.ours);
  for (const auto& p : weights.reference_module().named_parameters())
    if (!mapped.count(p.key()))
      throw DataError(recipe, "", "model",
                      "our parameter '" + p.key() + "' has no counterpart in the reference " +
                          options.from +
                          ": the recipe's architecture differs from the "
                          "reference's (e.g. model.visual_projection)");
}

// A tensor of vocabulary rows whose row count is not the vocabulary's: another vocabulary.
void refuse_vocabulary_mismatch(const ImportOptions& options, const agents::Workspace& ws,
                                const ReferenceTensor& tensor, const torch::Tensor& ours) {
  if (tensor.value.dim() == 0 || tensor.value.size(0) == ours.size(0)) return;
  throw DataError(tensor.file, "", tensor.name,
                  std::to_string(tensor.value.size(0)) +
                      " rows, one per word of the vocabulary "
                      "it was trained with; the vocabulary " +
                      options.vocabulary + " gives " + std::to_string(ws.tokenizer->vocab_size()) +
                      " ids under the " + data::to_string(ws.recipe.tokenizer_convention) +
                      " convention (docs/import.md): the checkpoint and the vocabulary do not "
                      "belong together");
}

void copy_tensors(const ImportOptions& options, const agents::Workspace& ws,
                  agents::ReferenceWeights& weights, const agents::ReferenceLayout& layout,
                  const ReferenceTensors& reference) {
  auto ours = weights.reference_module().named_parameters();
  std::set<std::string> used = layout.unused;
  torch::NoGradGuard no_grad;
  for (const auto& n : layout.names) {
    auto it = reference.find(n.reference);
    if (it == reference.end()) {
      const auto part = n.reference.substr(0, n.reference.find('.'));
      const auto index = static_cast<std::size_t>(
          std::find(layout.parts.begin(), layout.parts.end(), part) - layout.parts.begin());
      const auto& file = options.files[layout.one_checkpoint ? 0 : index];
      throw DataError(file, "", n.reference,
                      "missing: the reference " + options.from + " state dict must hold it (our " +
                          n.ours + ")");
    }
    auto& param = our_parameter(ours, n.ours, options);
    const auto& value = it->second.value;
    if (n.vocabulary_rows) refuse_vocabulary_mismatch(options, ws, it->second, param);
    if (value.sizes() != param.sizes())
      throw DataError(it->second.file, "", it->second.name,
                      "shape " + shape(value) + ", the recipe's model expects " + shape(param) +
                          " (our " + n.ours + "): check the recipe's sizes");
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
  return {{"from", options.from},
          {"files", files},
          {"vocabulary",
           {{"file", options.vocabulary},
            {"xxh64", hash::to_hex(hash::file_hash(options.vocabulary))}}}};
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
// The vocabulary convention of each code base (digest 9): where its start token is.
std::string source_convention(const std::string& from) {
  if (from == "seq2seq") return "mattersim";
  return from;  // speaker_follower, envdrop
}

recipe::Recipe import_recipe(const ImportOptions& options) {
  const auto& sources = reference_sources();
  if (std::find(sources.begin(), sources.end(), options.from) == sources.end())
    throw DataError("--from", "", "--from",
                    "expected seq2seq, speaker_follower or envdrop, got '" + options.from + "'");
  auto overrides = options.overrides;
  const auto plain = recipe::load_recipe(options.recipe_path, overrides);
  if (plain.tokenizer_kind != recipe::TokenizerKind::kWord)
    throw DataError(options.recipe_path, "", "tokenizer.kind",
                    "the reference code bases use a word vocabulary: expected \"word\", got \"" +
                        recipe::to_string(plain.tokenizer_kind) + "\"");
  if (options.vocabulary.empty())
    throw DataError("--vocab", "", "--vocab",
                    "the vocabulary the reference trained with is required (its "
                    "train_vocab.txt, or the file its build_vocab wrote): its line numbers are "
                    "the checkpoint's word ids, which vln does not guess");
  overrides.push_back("tokenizer.vocabulary=" + nlohmann::json(options.vocabulary).dump());
  overrides.push_back("tokenizer.convention=" + source_convention(options.from));
  auto recipe = recipe::load_recipe(options.recipe_path, overrides);
  agents::check_recipe(recipe);
  configure_runtime(recipe.threads);
  return recipe;
}

// The agent's reference layout; an agent without one, or of another code base, is refused.
agents::ReferenceLayout importable_layout(const ImportOptions& options, agents::Agent& agent) {
  auto* weights = agent.reference_weights();
  if (!weights)
    throw DataError(options.recipe_path, "", "agent.kind",
                    "agent.kind " + agent.kind() + " has no reference counterpart to import from");
  auto layout = weights->reference_layout();
  if (layout.source != options.from)
    throw DataError(options.recipe_path, "", "agent.kind",
                    "agent.kind " + agent.kind() + " imports from --from " + layout.source +
                        ", not " + options.from);
  return layout;
}

// The recipe's agent, built for an import, with its reference layout checked against it.
struct ImportTarget {
  std::unique_ptr<agents::Workspace> workspace;
  std::unique_ptr<agents::Agent> agent;
  agents::ReferenceLayout layout;
  agents::ReferenceWeights* weights = nullptr;
};

ImportTarget import_target(const ImportOptions& options) {
  ImportTarget t;
  const auto recipe = import_recipe(options);
  t.workspace = std::make_unique<agents::Workspace>(recipe);
  t.agent = agents::make_agent(*t.workspace, parse_device(recipe));
  t.layout = importable_layout(options, *t.agent);
  t.weights = t.agent->reference_weights();
  check_architecture(options, *t.agent, *t.weights, t.layout);
  return t;
}

}  // namespace

json reference_shapes(const ImportOptions& options) {
  const ImportTarget target = import_target(options);
  const auto& layout = target.layout;
  auto ours = target.weights->reference_module().named_parameters();
  json out = json::object();
  for (const auto& n : layout.names) {
    const auto dot = n.reference.find('.');
    out[n.reference.substr(0, dot)][n.reference.substr(dot + 1)] =
        our_parameter(ours, n.ours, options).sizes().vec();
  }
  return out;
}

void import_reference(const ImportOptions& options) {
  if (io::exists(options.out_dir + "/checkpoints/last.pt"))
    throw DataError(options.out_dir, "", "--out", "already holds a run; choose another --out");
  ImportTarget target = import_target(options);
  std::int64_t iteration = 0;
  const auto reference = read_reference(options, target.layout, iteration);
  copy_tensors(options, *target.workspace, *target.weights, target.layout, reference);
  write_run(options, *target.workspace, *target.agent, iteration);
  VLN_INFO("imported " << reference.size() << " reference tensors into " << options.out_dir);
}

json probe_run(const std::string& run_dir, const json& inputs) {
  auto run = load_run(run_dir, "best");
  auto* weights = run.agent->reference_weights();
  if (!weights)
    throw DataError(run_dir, "", "--probe-step",
                    "agent.kind " + run.agent->kind() + " has no reference counterpart");
  return weights->probe(inputs);
}

}  // namespace vln::interop
