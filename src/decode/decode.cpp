#include "vln/decode/decode.hpp"

#include <algorithm>

#include "vln/agents/decoding.hpp"
#include "vln/agents/workspace.hpp"
#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/data/dataset.hpp"
#include "vln/decode/speaker_run.hpp"
#include "vln/eval/results.hpp"
#include "vln/recipe/recipe.hpp"
#include "vln/train/checkpoint.hpp"
#include "vln/train/run_dir.hpp"
#include "vln/train/runtime.hpp"

namespace vln::decode {

using agents::decode_episodes;
using train::load_run;
using train::LoadedRun;

using nlohmann::json;
using recipe::load_recipe;
using recipe::Recipe;

namespace {}  // namespace

DecodedRun decode_run(const std::string& run_dir, const std::vector<data::Episode>& episodes,
                      const std::string& checkpoint, const std::string& data_dir,
                      const std::string& connectivity, bool progress, const std::string& ablate,
                      const agents::DecodeOptions& decoding) {
  std::vector<std::string> overrides;
  if (!data_dir.empty()) overrides.push_back("data.dir=" + json(data_dir).dump());
  if (!connectivity.empty()) overrides.push_back("data.connectivity=" + json(connectivity).dump());
  // The ablation flags are not part of the model signature, so the checkpoint loads as is.
  if (ablate == "vision")
    overrides.push_back("ablation.zero_vision=true");
  else if (ablate == "language")
    overrides.push_back("ablation.empty_instruction=true");
  else if (!ablate.empty())
    throw DataError(run_dir, "", "--ablate", "expected vision or language, got '" + ablate + "'");
  // Pragmatic inference needs a speaker run beside the follower: decode::decode_pragmatic.
  if (decoding.mode == "pragmatic")
    throw DataError(run_dir, "", "--decode",
                    "pragmatic decoding is decode::decode_pragmatic (vln_eval --decode pragmatic "
                    "--speaker RUN), not a mode of one agent");
  LoadedRun run = load_run(run_dir, checkpoint, overrides);
  const auto batch_size = run.workspace->recipe.batch_size;
  DecodedRun out;
  out.checkpoint_path = run.checkpoint_path;
  out.checkpoint_iteration = run.checkpoint_iteration;
  out.batch_size = batch_size;
  ProgressBar bar("decode", static_cast<std::int64_t>(episodes.size()), "episodes", progress);
  out.results =
      decode_episodes(*run.agent, episodes, static_cast<std::size_t>(batch_size), &bar, decoding);
  bar.finish();
  out.graphs = run.workspace->graphs;
  return out;
}

RunEvaluation evaluate_run(const std::string& run_dir, const std::string& split,
                           const std::string& checkpoint, const std::string& data_dir,
                           const std::string& connectivity, bool progress,
                           const std::string& ablate, const agents::DecodeOptions& decoding) {
  const auto results_path = eval::run_results_path(
      run_dir, split, checkpoint, ablate, eval::decoding_tag(decoding.mode, decoding.beam_size));
  if (!results_path)
    throw DataError(checkpoint, "", "checkpoint",
                    "is not a checkpoint of the run " + run_dir +
                        ": its results would be taken for that run's");
  Recipe recipe =
      load_recipe(run_dir + "/recipe.json",
                  data_dir.empty() ? std::vector<std::string>{}
                                   : std::vector<std::string>{"data.dir=" + json(data_dir).dump()});
  data::Dataset dataset(recipe.data_dir, connectivity.empty() ? recipe.connectivity : connectivity);
  auto episodes = dataset.load_episodes(split);
  auto decoded =
      decode_run(run_dir, episodes, checkpoint, data_dir, connectivity, progress, ablate, decoding);
  eval::Evaluator evaluator(*decoded.graphs, episodes, dataset.split_path(split));
  RunEvaluation out;
  out.results_path = *results_path;
  io::write_file_atomic(out.results_path, eval::write_results(decoded.results));
  out.report = evaluator.evaluate(decoded.results, out.results_path);
  out.checkpoint_path = decoded.checkpoint_path;
  out.checkpoint_iteration = decoded.checkpoint_iteration;
  return out;
}

}  // namespace vln::decode
