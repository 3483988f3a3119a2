// Importing trained weights from the reference code bases into a vln run (vln_import):
// MatterSim's Seq2Seq (encoder + decoder state dicts), Speaker-Follower's follower or speaker
// (encoder + decoder snapshots; the recipe's agent.kind, follower or speaker, says which) and
// EnvDrop's listener or speaker (one state_dict checkpoint with 'encoder', 'decoder' and, for
// the listener, 'critic'; agent.kind envdrop or envdrop_speaker). The reference parameter names map
// one to one onto ours where the architectures agree; anything else is refused, naming the tensor
// or the recipe key.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace vln::interop {

struct ImportOptions {
  std::string from;                    ///< "seq2seq" | "speaker_follower" | "envdrop"
  std::vector<std::string> files;      ///< seq2seq / speaker_follower: ENC DEC; envdrop: one file
  std::string vocabulary;              ///< the reference's vocabulary file (train_vocab.txt)
  std::string recipe_path;             ///< the vln recipe describing the same architecture
  std::vector<std::string> overrides;  ///< --set key=value
  std::string out_dir;                 ///< the run directory to write (must not hold a run)
  std::string command_line;            ///< recorded in run.json
};

/// Reads the reference checkpoint(s), builds the recipe's agent with the reference's vocabulary
/// (its line numbers are the word ids; the start token placed as that code base places it:
/// tokenizer.convention), copies every tensor into it by the agent's reference layout
/// (agents::ReferenceWeights) and writes a run directory (recipe.json, the tokenizer, run.json,
/// checkpoints/last.pt and checkpoints/best_val_unseen.pt, iteration = the reference's
/// epoch/iteration if known, else 0) that vln_eval --run decodes. A missing, extra or mis-shaped
/// tensor -> DataError naming the file and the reference parameter; a vocabulary of another size
/// than the checkpoint's embedding -> DataError naming both files; an architecture the reference
/// does not have (projection, causal module, another agent.kind) -> DataError naming the recipe
/// key.
void import_reference(const ImportOptions& options);

/// An imported (or any) run's agent's one-step forward pass on `inputs`
/// (agents::ReferenceWeights::probe): how tests compare an import with the reference's code.
nlohmann::json probe_run(const std::string& run_dir, const nlohmann::json& inputs);

/// The reference tensors the recipe's model needs, as {"<part>": {"<name>": [sizes]}} with
/// part encoder / decoder (seq2seq, speaker_follower: the ENC and DEC files) or encoder /
/// decoder (/ critic) (envdrop: the checkpoint's entries): what a conversion script must save.
nlohmann::json reference_shapes(const ImportOptions& options);

/// "seq2seq", "speaker_follower", "envdrop"
const std::vector<std::string>& reference_sources();

}  // namespace vln::interop
