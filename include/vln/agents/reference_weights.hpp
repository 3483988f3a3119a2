// An agent's optional capability to take weights trained by a reference code base (vln_import;
// docs/import.md): how that code base saved the networks (files or checkpoint parts, tensor
// names, the tensors it saves but never uses) and a one-step forward pass on given inputs that
// tests compare with the reference's own (vln_import --probe-step). The agent says it; the import
// code never asks for a concrete agent type.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <utility>
#include <vector>

namespace vln::agents {

/// One of our parameters and the reference tensor it is copied from.
struct ReferenceName {
  std::string ours;       ///< our parameter's name inside ReferenceWeights::reference_module()
  std::string reference;  ///< "<part>.<name in that part's state dict>"
  bool vocabulary_rows = false;  ///< its first dimension is the vocabulary size
};

/// How a reference code base saves an agent's networks (reference digest 9).
struct ReferenceLayout {
  std::string source;              ///< the code base: "seq2seq" | "speaker_follower" | "envdrop"
  std::vector<std::string> parts;  ///< one state dict per file, in this order (ENC DEC), or ...
  bool one_checkpoint = false;     ///< ... the entries of one file {part: {"state_dict", ...}}
  std::vector<ReferenceName> names;
  std::set<std::string> unused;  ///< "<part>.<name>": saved by the reference, never used by it
};

class ReferenceWeights {
 public:
  virtual ~ReferenceWeights() = default;
  virtual ReferenceLayout reference_layout() const = 0;
  /// The module that ReferenceName::ours names parameters of.
  virtual torch::nn::Module& reference_module() = 0;
  /// One forward pass in eval mode without gradients on `inputs` (a JSON object of nested
  /// arrays; the keys each agent reads are listed in vln_import --help): {"logits": [...]}, or
  /// for a speaker asked {"decode": true} the greedy instructions {"tokens": [[...], ...]}.
  virtual nlohmann::json probe(const nlohmann::json& inputs) = 0;
};

// ---- Helpers for the agents' name tables and probes ------------------------------------------

/// nn.LSTMCell (or nn.LSTM layer 0 with suffix "_l0", its reverse with "_l0_reverse"):
/// weight_ih, weight_hh, bias_ih, bias_hh, ours <- reference + suffix.
void add_lstm_names(std::vector<ReferenceName>& out, const std::string& ours,
                    const std::string& reference, const std::string& suffix);
/// LibTorch's nn::LSTM layer 0 (named as PyTorch names it) <- the reference's nn.LSTM layer 0 or
/// its reverse direction (`suffix` "" or "_reverse").
void add_lstm_layer_names(std::vector<ReferenceName>& out, const std::string& ours,
                          const std::string& reference, const std::string& suffix);
/// nn.Linear: weight (and bias).
void add_linear_names(std::vector<ReferenceName>& out, const std::string& ours,
                      const std::string& reference, bool bias = true);

/// MatterSim's EncoderLSTM, which Speaker-Follower's follower keeps: embedding (vocabulary rows),
/// nn.LSTM "lstm" layer 0, encoder2decoder; ours "encoder.*" (an LSTMCell: the same weights).
void add_mattersim_encoder_names(std::vector<ReferenceName>& out);

/// inputs[key] (nested arrays of numbers) as a CPU tensor of `type`; DataError naming the key
/// when it is missing or not numbers.
torch::Tensor probe_tensor(const nlohmann::json& inputs, const char* key, torch::ScalarType type);
/// {"logits": nested arrays} of a tensor of any rank.
nlohmann::json probe_logits(const torch::Tensor& logits);
/// The instruction inputs of a listener's probe: "instruction" (a list of texts, each encoded by
/// `encode`, the agent's own encoding, and padded with 0) or "tokens" + "lengths".
std::pair<torch::Tensor, torch::Tensor> probe_instructions(
    const nlohmann::json& inputs,
    const std::function<std::vector<std::int64_t>(const std::string&)>& encode);

}  // namespace vln::agents
