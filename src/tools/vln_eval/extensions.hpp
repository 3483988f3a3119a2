// The parts of vln_eval_full that need heavy libraries: pictures (viz, OpenCV) and trained runs
// (train, LibTorch).
#pragma once

#include "eval_cli.hpp"

namespace vln::tools {

/// What vln_eval_full adds: draw_episodes and, with the train module, the trained-run functions
/// below. Its main and the tests that drive its command line in-process use this.
EvalExtensions full_eval_extensions();

/// Pictures of the first request.count scored episodes (split order) into request.dir.
void draw_episodes(const DrawRequest& request, const eval::Evaluator& evaluator,
                   const eval::EvalReport& report, const std::vector<eval::AgentResult>& results,
                   const graph::NavGraphSet& graphs);

#ifdef VLN_HAVE_TRAIN
/// The data directory and connectivity of the run's recipe.json (read by recipe::load_recipe).
RunDataset trained_run_dataset(const std::string& run_dir);
/// Decode with the run's checkpoint as the request says (decode::decode_run).
RunDecode decode_trained_run(const RunRequest& request, const std::vector<data::Episode>& episodes);
/// A speaker run's instructions for request.split and their BLEU (decode::evaluate_speaker_run).
SpeakerScore describe_trained_run(const RunRequest& request);
#endif

}  // namespace vln::tools
