#include "vln/train/checkpoint.hpp"

#include <cstring>
#include <sstream>

#include "vln/core/error.hpp"
#include "vln/core/hash.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"

namespace vln::train {

std::string checkpoint_file_bytes(const std::string& archive) {
  std::string out("VLNCKPT1", 8);
  for (std::uint64_t v : {static_cast<std::uint64_t>(archive.size()), hash::content_hash(archive)})
    for (int i = 0; i < 8; ++i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
  return out + archive;
}

bool has_checkpoint_envelope(std::string_view bytes) {
  return bytes.substr(0, 8) == "VLNCKPT1";
}

namespace {
constexpr const char* kFormat = "vln-checkpoint-1";

// The file is a short envelope around LibTorch's zip archive: magic, the archive's length and
// its XXH3-64, then the archive. A damaged file is refused here, before LibTorch parses it
// (its archive reader crashes on some damaged inputs). Files without the envelope (written
// before it) are read as bare archives with a warning.
constexpr std::size_t kEnvelopeSize = 24;

std::uint64_t get_u64(const std::string& in, std::size_t at) {
  std::uint64_t v = 0;
  for (int i = 0; i < 8; ++i)
    v |= static_cast<std::uint64_t>(static_cast<unsigned char>(in[at + i])) << (8 * i);
  return v;
}

// The archive inside `bytes` (its offset), after checking the envelope.
std::size_t archive_offset(const std::string& bytes, const std::string& path) {
  if (bytes.size() < kEnvelopeSize || !has_checkpoint_envelope(bytes)) {
    VLN_WARN(path << ": checkpoint without a checksummed envelope (written by an older vln); "
                     "read as a bare archive");
    return 0;
  }
  const std::uint64_t length = get_u64(bytes, 8), checksum = get_u64(bytes, 16);
  if (length != bytes.size() - kEnvelopeSize)
    throw DataError(path, "checkpoint", "length",
                    "the envelope says " + std::to_string(length) +
                        " archive bytes, the file has " +
                        std::to_string(bytes.size() - kEnvelopeSize) + ": truncated or damaged");
  const std::string_view archive(bytes.data() + kEnvelopeSize, bytes.size() - kEnvelopeSize);
  if (hash::content_hash(archive) != checksum)
    throw DataError(path, "checkpoint", "checksum",
                    "the archive's bytes do not match the checksum stored when it was saved: "
                    "the file is corrupted; use another checkpoint or retrain");
  return kEnvelopeSize;
}

std::string hex(std::uint64_t v) {
  std::ostringstream out;
  out << std::hex << v;
  return out.str();
}

// FNV-1a over 64-bit words: every step is a bijection of the state, so any change to one word
// changes the result; one multiply per 8 bytes, cheap beside reading the file.
class PayloadHash {
 public:
  void add(const void* data, std::size_t size) {
    const auto* bytes = static_cast<const unsigned char*>(data);
    std::size_t at = 0;
    for (; at + 8 <= size; at += 8) {
      std::uint64_t word;
      std::memcpy(&word, bytes + at, 8);
      mix(word);
    }
    for (; at < size; ++at) mix(bytes[at]);
    mix(size);
  }
  void add(const std::string& text) { add(text.data(), text.size()); }
  void add(const torch::Tensor& tensor) {
    if (!tensor.defined()) return add("undefined");
    auto cpu = tensor.detach().to(torch::kCPU).contiguous();
    add(std::string(c10::toString(cpu.scalar_type())));
    add(cpu.sizes().data(), cpu.sizes().size() * sizeof(std::int64_t));
    add(cpu.data_ptr(), cpu.numel() * cpu.element_size());
  }
  std::string hex_value() const { return hex(state_); }

 private:
  void mix(std::uint64_t word) {
    state_ ^= word;
    state_ *= 0x100000001b3ULL;
  }
  std::uint64_t state_ = 0xcbf29ce484222325ULL;
};

constexpr const char* kChecksumAlgorithm = "fnv1a-64 over 64-bit words";
}  // namespace

std::string model_checksum(torch::nn::Module& model) {
  PayloadHash hash;
  for (const auto& p : model.named_parameters()) hash.add(p.key()), hash.add(p.value());
  for (const auto& b : model.named_buffers()) hash.add(b.key()), hash.add(b.value());
  return hash.hex_value();
}

std::string optimizer_checksum(torch::optim::Optimizer& optimizer) {
  PayloadHash hash;
  auto& state = optimizer.state();
  for (auto& group : optimizer.param_groups()) {
    for (auto& param : group.params()) {
      auto it = state.find(c10::guts::to_string(param.unsafeGetTensorImpl()));
      if (it == state.end()) {
        hash.add("no state");
        continue;
      }
      auto* adam = dynamic_cast<torch::optim::AdamParamState*>(it->second.get());
      VLN_CHECK(adam, "optimizer_checksum knows only Adam's state");
      std::int64_t step = adam->step();
      hash.add(&step, sizeof step);
      hash.add(adam->exp_avg());
      hash.add(adam->exp_avg_sq());
      hash.add(adam->max_exp_avg_sq());
    }
  }
  return hash.hex_value();
}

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
    s.tokenizer_fingerprint =
        std::stoull(j.at("tokenizer_fingerprint").get<std::string>(), nullptr, 16);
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
                      std::string("does not match the recipe/dataset: ") + what + " is " +
                          have[key].dump() + " in the checkpoint but " + want[key].dump() +
                          " for this run");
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
  using nlohmann::json;
  json meta = {{"format", kFormat},
               {"iteration", state.iteration},
               {"signature", state.signature.to_json()},
               {"trainer", state.trainer},
               {"recipe", state.recipe},
               {"checksums",
                {{"algorithm", kChecksumAlgorithm},
                 {"model", model_checksum(model)},
                 {"optimizer", optimizer ? json(optimizer_checksum(*optimizer)) : json(nullptr)}}}};
  archive.write("meta", c10::IValue(meta.dump()));
  std::ostringstream bytes;
  archive.save_to(bytes);
  io::write_file_atomic(path, checkpoint_file_bytes(bytes.str()));
}

namespace {
CheckpointState parse_state(torch::serialize::InputArchive& archive, const std::string& path) {
  c10::IValue meta_value;
  if (!archive.try_read("meta", meta_value) || !meta_value.isString())
    throw DataError(path, "checkpoint", "meta", "not a vln checkpoint (no metadata)");
  auto meta = nlohmann::json::parse(meta_value.toStringRef(), nullptr, false);
  const auto format = meta.is_object() ? meta.find("format") : meta.end();
  if (meta.is_discarded() || !meta.is_object() || format == meta.end() || !format->is_string() ||
      *format != kFormat)
    throw DataError(path, "checkpoint", "format", std::string("expected ") + kFormat);
  // A metadata record without a field (or with one of another type) is a DataError naming it.
  auto field = [&](const char* key, bool (nlohmann::json::*is_type)() const noexcept,
                   const char* expected) -> const nlohmann::json& {
    auto it = meta.find(key);
    if (it == meta.end() || !((*it).*is_type)())
      throw DataError(path, "checkpoint", std::string("meta.") + key,
                      std::string("expected ") + expected);
    return *it;
  };
  CheckpointState state;
  state.iteration =
      field("iteration", &nlohmann::json::is_number_integer, "an integer").get<std::int64_t>();
  state.signature =
      ModelSignature::from_json(field("signature", &nlohmann::json::is_object, "an object"), path);
  state.trainer = field("trainer", &nlohmann::json::is_object, "an object");
  state.recipe = field("recipe", &nlohmann::json::is_object, "an object");
  state.checksums = meta.value("checksums", nlohmann::json());
  return state;
}

// Compare a checksum recorded at save time with the one of what was loaded.
void verify_checksum(const CheckpointState& state, const char* part, const std::string& loaded,
                     const std::string& path) {
  const auto& sums = state.checksums;
  if (!sums.is_null() && !sums.is_object())
    throw DataError(path, "checkpoint", "checksums", "expected an object");
  if (sums.is_null()) {
    VLN_WARN(path << ": checkpoint written before checksums were recorded; its " << part
                  << " tensors are loaded unverified");
    return;
  }
  auto it = sums.find(part);
  if (it == sums.end() || !it->is_string())
    throw DataError(path, "checkpoint", std::string("checksums.") + part,
                    "missing: the checkpoint records checksums but none for its " +
                        std::string(part) + " tensors");
  if (it->get<std::string>() != loaded)
    throw DataError(path, "checkpoint", std::string("checksums.") + part,
                    "the " + std::string(part) + " tensors' bytes do not match the checksum " +
                        "stored when the checkpoint was saved (stored " + it->get<std::string>() +
                        ", read " + loaded +
                        "): the file is corrupted; use another checkpoint or retrain");
}

torch::serialize::InputArchive open_archive(const std::string& path, std::string& bytes) {
  bytes = io::read_file(path);
  const std::size_t offset = archive_offset(bytes, path);
  torch::serialize::InputArchive archive;
  try {
    archive.load_from(bytes.data() + offset, bytes.size() - offset);
  } catch (const std::exception&) {
    // c10::Error for a broken zip, torch::jit::ErrorReport for broken TorchScript inside it.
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
  // A corrupted archive fails inside LibTorch with c10::Error or std::runtime_error (a size
  // tensor that no longer matches its entries); either way the file is refused by name.
  const char* part = "model";
  try {
    torch::serialize::InputArchive model_archive;
    archive.read("model", model_archive);
    model.load(model_archive);
    if (optimizer) {
      part = "optimizer";
      torch::serialize::InputArchive optimizer_archive;
      archive.read("optimizer", optimizer_archive);
      optimizer->load(optimizer_archive);
    }
  } catch (const c10::Error& e) {
    throw DataError(path, "checkpoint", part,
                    std::string("cannot load the tensors (the file is corrupted or does not fit "
                                "this model): ") +
                        e.what_without_backtrace());
  } catch (const std::exception& e) {
    throw DataError(path, "checkpoint", part,
                    std::string("cannot load the tensors (the file is corrupted or does not fit "
                                "this model): ") +
                        e.what());
  }
  verify_checksum(state, "model", model_checksum(model), path);
  if (optimizer) verify_checksum(state, "optimizer", optimizer_checksum(*optimizer), path);
  return state;
}

}  // namespace vln::train
