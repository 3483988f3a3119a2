// Checkpoints: one file (torch serialize archive) holding any number of named modules and
// optimisers (an agent's modules() / optimizers()), LibTorch's CPU RNG state, the trainer's
// batching/selection state, the iteration, a signature used to refuse a checkpoint that does
// not fit the agent or the dataset, and checksums of the tensors' bytes that refuse a
// corrupted file. Written atomically (temp + rename) inside a checksummed envelope.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "vln/agents/agent.hpp"

namespace vln::train {

/// Throws vln::DataError(source, "checkpoint", "signature.<key>", "checkpoint has X, run
/// expects Y") for the first key (depth first, nested keys joined by '.') whose value differs.
void check_signature(const nlohmann::json& stored, const nlohmann::json& expected,
                     const std::string& source);

struct CheckpointState {
  std::int64_t iteration = 0;                    ///< iterations completed
  nlohmann::json signature;                      ///< the agent's signature() at save time
  nlohmann::json trainer;                        ///< batching cursor, selection, ...
  nlohmann::json recipe;                         ///< resolved recipe at save time
  std::vector<std::string> modules, optimizers;  ///< the names stored, in save order
  /// {"algorithm", "modules": {name: hash}, "optimizers": {name: hash}, "rng": hash}: hashes
  /// of the tensors' bytes at save time.
  nlohmann::json checksums;
};

/// Hash of every parameter's and buffer's name, dtype, shape and bytes.
std::string module_checksum(torch::nn::Module& module);
/// Hash of the per-parameter state (Adam, RMSprop or SGD), in parameter order.
std::string optimizer_checksum(torch::optim::Optimizer& optimizer);

/// Save the modules, optimisers, LibTorch's CPU RNG state and `state` to `path` atomically.
void save_checkpoint(const std::string& path, const std::vector<agents::NamedModule>& modules,
                     const std::vector<agents::NamedOptimizer>& optimizers,
                     const CheckpointState& state);
/// A checkpoint file's bytes: the checksummed envelope (magic "VLNCKPT1", the archive's length
/// and XXH3-64, little-endian) followed by LibTorch's `archive` bytes; what save_checkpoint
/// writes and the readers check before LibTorch parses anything.
std::string checkpoint_file_bytes(const std::string& archive);
/// Whether `bytes` start with the envelope's magic (files written before it do not).
bool has_checkpoint_envelope(std::string_view bytes);

/// Read only the state (cheap: no tensors are copied into a model). Errors name the path.
CheckpointState read_checkpoint_state(const std::string& path);

/// Check the signature against `expected`, then load every module of `modules` (and of
/// `optimizers`; pass none to leave optimisers alone, as decoding does) by name, which must
/// already have the right shapes, verify them against the stored checksums, and restore the RNG
/// state when `restore_rng`. A module or optimiser the file lacks, or a checksum mismatch ->
/// DataError(path, "checkpoint", "modules.<name>" | "optimizers.<name>" | "checksums.<...>").
CheckpointState load_checkpoint(const std::string& path, const nlohmann::json& expected,
                                const std::vector<agents::NamedModule>& modules,
                                const std::vector<agents::NamedOptimizer>& optimizers,
                                bool restore_rng);

}  // namespace vln::train
