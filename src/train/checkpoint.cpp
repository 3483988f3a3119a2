#include "vln/train/checkpoint.hpp"

#include <ATen/CPUGeneratorImpl.h>

#include <algorithm>
#include <cstring>
#include <mutex>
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
constexpr const char* kFormat = "vln-checkpoint-2";
// Checkpoints of one Seq2Seq model + Adam, written before the agent interface.
constexpr const char* kOldFormat = "vln-checkpoint-1";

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

std::string module_checksum(torch::nn::Module& module) {
  PayloadHash hash;
  for (const auto& p : module.named_parameters()) hash.add(p.key()), hash.add(p.value());
  for (const auto& b : module.named_buffers()) hash.add(b.key()), hash.add(b.value());
  return hash.hex_value();
}

namespace {
void add_state(PayloadHash& hash, torch::optim::OptimizerParamState& state) {
  if (auto* adam = dynamic_cast<torch::optim::AdamParamState*>(&state)) {
    std::int64_t step = adam->step();
    hash.add(&step, sizeof step);
    hash.add(adam->exp_avg());
    hash.add(adam->exp_avg_sq());
    hash.add(adam->max_exp_avg_sq());
  } else if (auto* rms = dynamic_cast<torch::optim::RMSpropParamState*>(&state)) {
    std::int64_t step = rms->step();
    hash.add(&step, sizeof step);
    hash.add(rms->square_avg());
    hash.add(rms->momentum_buffer());
    hash.add(rms->grad_avg());
  } else if (auto* sgd = dynamic_cast<torch::optim::SGDParamState*>(&state)) {
    hash.add(sgd->momentum_buffer());
  } else {
    VLN_CHECK(false, "optimizer_checksum knows Adam, RMSprop and SGD states only");
  }
}
}  // namespace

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
      add_state(hash, *it->second);
    }
  }
  return hash.hex_value();
}

namespace {
std::string tensor_checksum(const torch::Tensor& tensor) {
  PayloadHash hash;
  hash.add(tensor);
  return hash.hex_value();
}

torch::Tensor cpu_rng_state() {
  auto generator = at::detail::getDefaultCPUGenerator();
  std::lock_guard<std::mutex> lock(generator.mutex());
  return generator.get_state();
}

void set_cpu_rng_state(const torch::Tensor& state) {
  auto generator = at::detail::getDefaultCPUGenerator();
  std::lock_guard<std::mutex> lock(generator.mutex());
  generator.set_state(state);
}

void flatten_differences(const nlohmann::json& have, const nlohmann::json& want,
                         const std::string& prefix, const std::string& source) {
  if (have.is_object() && want.is_object()) {
    for (const auto& [key, value] : want.items())
      flatten_differences(have.contains(key) ? have[key] : nlohmann::json(), value,
                          prefix + "." + key, source);
    for (const auto& [key, value] : have.items())
      if (!want.contains(key))
        flatten_differences(value, nlohmann::json(), prefix + "." + key, source);
    return;
  }
  if (have != want)
    throw DataError(source, "checkpoint", prefix,
                    "does not match the recipe/dataset: the checkpoint has " + have.dump() +
                        ", this run expects " + want.dump());
}
}  // namespace

void check_signature(const nlohmann::json& stored, const nlohmann::json& expected,
                     const std::string& source) {
  flatten_differences(stored, expected, "signature", source);
}

void save_checkpoint(const std::string& path, const std::vector<agents::NamedModule>& modules,
                     const std::vector<agents::NamedOptimizer>& optimizers,
                     const CheckpointState& state) {
  using nlohmann::json;
  torch::serialize::OutputArchive archive;
  json module_names = json::array(), optimizer_names = json::array();
  json module_sums = json::object(), optimizer_sums = json::object();
  for (const auto& m : modules) {
    torch::serialize::OutputArchive part;
    m.module->save(part);
    archive.write("module." + m.name, part);
    module_names.push_back(m.name);
    module_sums[m.name] = module_checksum(*m.module);
  }
  for (const auto& o : optimizers) {
    torch::serialize::OutputArchive part;
    o.optimizer->save(part);
    archive.write("optimizer." + o.name, part);
    optimizer_names.push_back(o.name);
    optimizer_sums[o.name] = optimizer_checksum(*o.optimizer);
  }
  const auto rng = cpu_rng_state();
  archive.write("rng.cpu", rng);
  json meta = {{"format", kFormat},
               {"iteration", state.iteration},
               {"signature", state.signature},
               {"trainer", state.trainer},
               {"recipe", state.recipe},
               {"modules", module_names},
               {"optimizers", optimizer_names},
               {"checksums",
                {{"algorithm", kChecksumAlgorithm},
                 {"modules", module_sums},
                 {"optimizers", optimizer_sums},
                 {"rng", tensor_checksum(rng)}}}};
  archive.write("meta", c10::IValue(meta.dump()));
  std::ostringstream bytes;
  archive.save_to(bytes);
  io::write_file_atomic(path, checkpoint_file_bytes(bytes.str()));
}

namespace {
using nlohmann::json;

CheckpointState parse_state(torch::serialize::InputArchive& archive, const std::string& path) {
  c10::IValue meta_value;
  if (!archive.try_read("meta", meta_value) || !meta_value.isString())
    throw DataError(path, "checkpoint", "meta", "not a vln checkpoint (no metadata)");
  auto meta = json::parse(meta_value.toStringRef(), nullptr, false);
  const auto format = meta.is_object() ? meta.find("format") : meta.end();
  if (!meta.is_discarded() && meta.is_object() && format != meta.end() && *format == kOldFormat)
    throw DataError(path, "checkpoint", "format",
                    std::string(kOldFormat) +
                        " was written by vln before the agent interface (one model, one "
                        "optimiser); this vln reads " +
                        kFormat + ": retrain the run");
  if (meta.is_discarded() || !meta.is_object() || format == meta.end() || !format->is_string() ||
      *format != kFormat)
    throw DataError(path, "checkpoint", "format", std::string("expected ") + kFormat);
  // A metadata record without a field (or with one of another type) is a DataError naming it.
  auto field = [&](const char* key, bool (json::*is_type)() const noexcept,
                   const char* expected) -> const json& {
    auto it = meta.find(key);
    if (it == meta.end() || !((*it).*is_type)())
      throw DataError(path, "checkpoint", std::string("meta.") + key,
                      std::string("expected ") + expected);
    return *it;
  };
  auto names = [&](const char* key) {
    std::vector<std::string> out;
    for (const auto& name : field(key, &json::is_array, "an array of names")) {
      if (!name.is_string())
        throw DataError(path, "checkpoint", std::string("meta.") + key, "expected names");
      out.push_back(name.get<std::string>());
    }
    return out;
  };
  CheckpointState state;
  state.iteration = field("iteration", &json::is_number_integer, "an integer").get<std::int64_t>();
  state.signature = field("signature", &json::is_object, "an object");
  state.trainer = field("trainer", &json::is_object, "an object");
  state.recipe = field("recipe", &json::is_object, "an object");
  state.modules = names("modules");
  state.optimizers = names("optimizers");
  state.checksums = field("checksums", &json::is_object, "an object");
  return state;
}

// Compare a checksum recorded at save time with the one of what was loaded.
void verify_checksum(const CheckpointState& state, const std::string& group,
                     const std::string& name, const std::string& loaded, const std::string& path) {
  const std::string key = "checksums." + group + (name.empty() ? "" : "." + name);
  const json* stored = &state.checksums;
  if (stored->contains(group)) stored = &(*stored)[group];
  if (!name.empty() && stored->is_object() && stored->contains(name)) stored = &(*stored)[name];
  if (!stored->is_string())
    throw DataError(path, "checkpoint", key, "missing: no checksum for these tensors");
  if (stored->get<std::string>() != loaded)
    throw DataError(path, "checkpoint", key,
                    "the tensors' bytes do not match the checksum stored when the checkpoint was "
                    "saved (stored " +
                        stored->get<std::string>() + ", read " + loaded +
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

void require_stored(const std::vector<std::string>& stored, const std::string& name,
                    const std::string& group, const std::string& path) {
  if (std::find(stored.begin(), stored.end(), name) == stored.end())
    throw DataError(path, "checkpoint", group + "." + name,
                    "not in the checkpoint (it holds " + json(stored).dump() +
                        "): written by another agent or configuration");
}

// Runs `load`; LibTorch's failures on a damaged or foreign archive become a DataError naming
// the part being read.
template <typename Load>
void load_part(const std::string& path, const std::string& part, Load&& load) {
  try {
    load();
  } catch (const c10::Error& e) {
    throw DataError(path, "checkpoint", part,
                    std::string("cannot load the tensors (the file is corrupted or does not fit "
                                "this agent): ") +
                        e.what_without_backtrace());
  } catch (const std::exception& e) {
    throw DataError(path, "checkpoint", part,
                    std::string("cannot load the tensors (the file is corrupted or does not fit "
                                "this agent): ") +
                        e.what());
  }
}
}  // namespace

CheckpointState read_checkpoint_state(const std::string& path) {
  std::string bytes;
  auto archive = open_archive(path, bytes);
  return parse_state(archive, path);
}

CheckpointState load_checkpoint(const std::string& path, const nlohmann::json& expected,
                                const std::vector<agents::NamedModule>& modules,
                                const std::vector<agents::NamedOptimizer>& optimizers,
                                bool restore_rng) {
  std::string bytes;
  auto archive = open_archive(path, bytes);
  auto state = parse_state(archive, path);
  check_signature(state.signature, expected, path);
  for (const auto& m : modules) {
    require_stored(state.modules, m.name, "modules", path);
    load_part(path, "modules." + m.name, [&] {
      torch::serialize::InputArchive part;
      archive.read("module." + m.name, part);
      m.module->load(part);
    });
    verify_checksum(state, "modules", m.name, module_checksum(*m.module), path);
  }
  for (const auto& o : optimizers) {
    require_stored(state.optimizers, o.name, "optimizers", path);
    load_part(path, "optimizers." + o.name, [&] {
      torch::serialize::InputArchive part;
      archive.read("optimizer." + o.name, part);
      o.optimizer->load(part);
    });
    verify_checksum(state, "optimizers", o.name, optimizer_checksum(*o.optimizer), path);
  }
  if (restore_rng) {
    torch::Tensor rng;
    load_part(path, "rng.cpu", [&] { archive.read("rng.cpu", rng); });
    verify_checksum(state, "rng", "", tensor_checksum(rng), path);
    load_part(path, "rng.cpu", [&] { set_cpu_rng_state(rng); });
  }
  return state;
}

}  // namespace vln::train
