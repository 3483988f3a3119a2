#include "vln/train/checkpoint.hpp"

#include <sstream>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"

namespace vln::train {
namespace {
constexpr const char* kFormat = "vln-checkpoint-1";

std::string hex(std::uint64_t v) {
  std::ostringstream out;
  out << std::hex << v;
  return out.str();
}
}  // namespace

nlohmann::json ModelSignature::to_json() const {
  return {{"vocab_size", vocab_size},
          {"tokenizer_fingerprint", hex(tokenizer_fingerprint)},
          {"tokenizer_kind", tokenizer_kind},
          {"feature_dim", feature_dim},
          {"word_embedding", word_embedding},
          {"action_embedding", action_embedding},
          {"hidden", hidden},
          {"causal", causal},
          {"dataset_fingerprint", dataset_fingerprint}};
}

ModelSignature ModelSignature::from_json(const nlohmann::json& j, const std::string& source) {
  try {
    ModelSignature s;
    s.vocab_size = j.at("vocab_size");
    s.tokenizer_fingerprint = std::stoull(j.at("tokenizer_fingerprint").get<std::string>(), nullptr, 16);
    s.tokenizer_kind = j.at("tokenizer_kind");
    s.feature_dim = j.at("feature_dim");
    s.word_embedding = j.at("word_embedding");
    s.action_embedding = j.at("action_embedding");
    s.hidden = j.at("hidden");
    s.causal = j.at("causal");
    s.dataset_fingerprint = j.at("dataset_fingerprint");
    return s;
  } catch (const std::exception& e) {
    throw DataError(source, "checkpoint", "signature", std::string("malformed: ") + e.what());
  }
}

void ModelSignature::check_matches(const ModelSignature& expected,
                                   const std::string& source) const {
  auto have = to_json(), want = expected.to_json();
  const char* explain[][2] = {
      {"vocab_size", "tokenizer vocabulary size"},
      {"tokenizer_kind", "tokenizer kind"},
      {"tokenizer_fingerprint", "tokenizer vocabulary (different words or model)"},
      {"feature_dim", "feature dimension (0 = no-vision)"},
      {"word_embedding", "model.word_embedding"},
      {"action_embedding", "model.action_embedding"},
      {"hidden", "model.hidden"},
      {"causal", "causal.enabled"},
      {"dataset_fingerprint", "dataset (train split / features)"},
  };
  for (const auto& [key, what] : explain) {
    if (have[key] != want[key])
      throw DataError(source, "checkpoint", key,
                      std::string("does not match the recipe/dataset: ") + what +
                          " is " + have[key].dump() + " in the checkpoint but " +
                          want[key].dump() + " for this run");
  }
}

void save_checkpoint(const std::string& path, torch::nn::Module& model,
                     torch::optim::Optimizer* optimizer, const CheckpointState& state) {
  torch::serialize::OutputArchive archive;
  torch::serialize::OutputArchive model_archive;
  model.save(model_archive);
  archive.write("model", model_archive);
  if (optimizer) {
    torch::serialize::OutputArchive optimizer_archive;
    optimizer->save(optimizer_archive);
    archive.write("optimizer", optimizer_archive);
  }
  nlohmann::json meta = {{"format", kFormat},
                         {"iteration", state.iteration},
                         {"signature", state.signature.to_json()},
                         {"trainer", state.trainer},
                         {"recipe", state.recipe}};
  archive.write("meta", c10::IValue(meta.dump()));
  std::ostringstream bytes;
  archive.save_to(bytes);
  io::write_file_atomic(path, bytes.str());
}

namespace {
CheckpointState parse_state(torch::serialize::InputArchive& archive, const std::string& path) {
  c10::IValue meta_value;
  if (!archive.try_read("meta", meta_value) || !meta_value.isString())
    throw DataError(path, "checkpoint", "meta", "not a vln checkpoint (no metadata)");
  auto meta = nlohmann::json::parse(meta_value.toStringRef(), nullptr, false);
  if (meta.is_discarded() || meta.value("format", "") != kFormat)
    throw DataError(path, "checkpoint", "format", std::string("expected ") + kFormat);
  CheckpointState state;
  state.iteration = meta.at("iteration");
  state.signature = ModelSignature::from_json(meta.at("signature"), path);
  state.trainer = meta.at("trainer");
  state.recipe = meta.at("recipe");
  return state;
}

torch::serialize::InputArchive open_archive(const std::string& path, std::string& bytes) {
  bytes = io::read_file(path);
  torch::serialize::InputArchive archive;
  try {
    archive.load_from(bytes.data(), bytes.size());
  } catch (const c10::Error& e) {
    throw DataError(path, "checkpoint", "", "not a readable checkpoint archive");
  }
  return archive;
}
}  // namespace

CheckpointState read_checkpoint_state(const std::string& path) {
  std::string bytes;
  auto archive = open_archive(path, bytes);
  return parse_state(archive, path);
}

CheckpointState load_checkpoint(const std::string& path, const ModelSignature& expected,
                                torch::nn::Module& model, torch::optim::Optimizer* optimizer) {
  std::string bytes;
  auto archive = open_archive(path, bytes);
  auto state = parse_state(archive, path);
  state.signature.check_matches(expected, path);
  try {
    torch::serialize::InputArchive model_archive;
    archive.read("model", model_archive);
    model.load(model_archive);
    if (optimizer) {
      torch::serialize::InputArchive optimizer_archive;
      archive.read("optimizer", optimizer_archive);
      optimizer->load(optimizer_archive);
    }
  } catch (const c10::Error& e) {
    throw DataError(path, "checkpoint", "model",
                    std::string("parameters do not fit the model: ") + e.what_without_backtrace());
  }
  return state;
}

}  // namespace vln::train
