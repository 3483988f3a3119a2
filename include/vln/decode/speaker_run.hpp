// What a trained speaker run does after training: write instructions for a split's routes and
// score them with BLEU (`vln_eval --run SPEAKER --split S`), and write one instruction per
// augmentation path (`vln_augment`), the speaker-written training data of Speaker-Follower's
// augmentation (reference digest 5.4).
#pragma once

#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "vln/agents/agent.hpp"
#include "vln/agents/workspace.hpp"
#include "vln/core/progress.hpp"
#include "vln/data/episode.hpp"
#include "vln/data/generated_instructions.hpp"
#include "vln/eval/bleu.hpp"
#include "vln/recipe/recipe.hpp"

namespace vln::decode {

struct SpeakerEvaluation {
  double bleu = 0, unpenalized_bleu = 0;  ///< x100, as the reference reports
  std::int64_t paths_scored = 0, paths_skipped = 0;
  eval::InstructionScore score;   ///< the whole score (precisions, lengths) for reports
  std::string instructions_path;  ///< the reference's {"instr_id": {"words": [...]}} file
  std::string r2r_path;           ///< the same instructions in R2R format, for reading
  std::string checkpoint_path;
  std::int64_t checkpoint_iteration = 0;
};

/// Describe every path of `split` with a speaker run's checkpoint, write
/// <run>/instructions_<split>[_<checkpoint>].json and <run>/R2R_<split>_speaker[_...].json, and
/// score them with BLEU against the split's references.
SpeakerEvaluation evaluate_speaker_run(const std::string& run_dir, const std::string& split,
                                       const std::string& checkpoint = "best",
                                       const std::string& data_dir = "",
                                       const agents::DecodeOptions& options = {},
                                       bool progress = true);

struct AugmentationSummary {
  std::int64_t paths = 0;
  std::string out_path, provenance_path;
};

/// One instruction per path of `paths_file` (R2R format; instructions, if any, are ignored)
/// from the speaker run's checkpoint, written to `out_path` in R2R format (one instruction per
/// path) beside `<out_path>.provenance.json` (the speaker run, checkpoint and its SHA-256,
/// iteration, decoding, the paths file and its SHA-256, git revision). Refuses to overwrite an
/// existing `out_path` unless `overwrite`.
AugmentationSummary augment_with_speaker(const std::string& run_dir, const std::string& paths_file,
                                         const std::string& out_path,
                                         const std::string& checkpoint = "best",
                                         const agents::DecodeOptions& options = {},
                                         bool overwrite = false, bool progress = true);

}  // namespace vln::decode
