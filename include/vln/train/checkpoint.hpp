// Checkpoints: one file (torch serialize archive) holding the model parameters, the optimiser
// state, the trainer's RNG/batching state, the iteration, and metadata used to refuse a
// checkpoint that does not fit the recipe or the dataset, and checksums of the tensors' bytes
// that refuse a corrupted file. Written atomically (temp + rename).
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

namespace vln::train {

/// What must match between a checkpoint and the run that loads it.
struct ModelSignature {
  int vocab_size = 0;
  std::uint64_t tokenizer_fingerprint = 0;  ///< Tokenizer::fingerprint()
  std::string tokenizer_kind;
  int feature_dim = 0;  ///< 0 = no-vision
  int word_embedding = 0, action_embedding = 0, hidden = 0;
  bool causal = false;
  std::string dataset_fingerprint;  ///< see dataset_fingerprint() in trainer.hpp

  nlohmann::json to_json() const;
  static ModelSignature from_json(const nlohmann::json& j, const std::string& source);
  /// Throws vln::DataError(source, "checkpoint", "<field>", "checkpoint has X, run expects Y")
  /// for the first differing field.
  void check_matches(const ModelSignature& expected, const std::string& source) const;
};

struct CheckpointState {
  std::int64_t iteration = 0;  ///< iterations completed
  ModelSignature signature;
  nlohmann::json trainer;  ///< batching cursor, RNG state, best score, ...
  nlohmann::json recipe;   ///< resolved recipe at save time
  /// {"algorithm", "model", "optimizer"}: hashes of the tensors' bytes at save time; null in
  /// checkpoints written before checksums were recorded.
  nlohmann::json checksums;
};

/// Hash of every parameter's and buffer's name, dtype, shape and bytes (metadata
/// checksums.model).
std::string model_checksum(torch::nn::Module& model);
/// Hash of the Adam state (step, moments) of every parameter, in parameter order
/// (checksums.optimizer).
std::string optimizer_checksum(torch::optim::Optimizer& optimizer);

/// Save model (+ optimiser if non-null) and state to `path` atomically.
void save_checkpoint(const std::string& path, torch::nn::Module& model,
                     torch::optim::Optimizer* optimizer, const CheckpointState& state);

/// A checkpoint file's bytes: the checksummed envelope (magic "VLNCKPT1", the archive's length
/// and XXH3-64, little-endian) followed by LibTorch's `archive` bytes; what save_checkpoint
/// writes and the readers check before LibTorch parses anything.
std::string checkpoint_file_bytes(const std::string& archive);
/// Whether `bytes` start with the envelope's magic (files written before it do not).
bool has_checkpoint_envelope(std::string_view bytes);

/// Read only the state (cheap: no tensors are copied into a model). Errors name the path.
CheckpointState read_checkpoint_state(const std::string& path);

/// Check the signature against `expected`, then load parameters (and the optimiser state if
/// non-null) into the given objects, which must already have the right shapes, and verify
/// them against the stored checksums: a mismatch -> DataError(path, "checkpoint",
/// "checksums.model" | "checksums.optimizer"); a checkpoint without checksums (written before
/// they were recorded) loads with a warning.
CheckpointState load_checkpoint(const std::string& path, const ModelSignature& expected,
                                torch::nn::Module& model, torch::optim::Optimizer* optimizer);

}  // namespace vln::train
