#include "extensions.hpp"
#include "vln/agents/registry.hpp"
#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/decode/decode.hpp"
#include "vln/decode/pragmatic.hpp"
#include "vln/decode/speaker_run.hpp"
#include "vln/recipe/recipe.hpp"
#include "vln/train/trainer.hpp"

namespace vln::tools {

RunDataset trained_run_dataset(const std::string& run_dir) {
  const std::string recipe_path = run_dir + "/recipe.json";
  if (!io::exists(recipe_path))
    throw DataError(run_dir, "", "--run", "not a training run (no recipe.json)");
  const recipe::Recipe recipe = recipe::load_recipe(recipe_path);
  const bool writes = agents::agent_kind(recipe).produces == agents::Produces::kInstructions;
  return {recipe.data_dir, recipe.connectivity, writes};
}

namespace {

RunDecode decode_pragmatic(const RunRequest& request, const std::vector<data::Episode>& episodes) {
  decode::PragmaticOptions options;
  options.search = {request.search, request.beam};
  options.speaker_run = request.speaker_run;
  options.lambda = request.lambda;
  options.lambda_split = request.lambda_split;
  options.select_on_reported_split = request.select_on_reported_split;
  options.physical_traversal = request.physical_traversal;
  auto decoded =
      decode::decode_pragmatic(request.run_dir, request.checkpoint, request.split, episodes,
                               options, request.data_dir, request.connectivity_dir);
  RunDecode out;
  out.results = std::move(decoded.results);
  out.graphs = std::move(decoded.graphs);
  out.checkpoint_path = decoded.checkpoint_path;
  out.checkpoint_iteration = decoded.checkpoint_iteration;
  out.choice_json = decoded.choice.dump(2) + "\n";
  return out;
}

}  // namespace

SpeakerScore describe_trained_run(const RunRequest& request) {
  agents::DecodeOptions decoding{request.decode, request.decode == "beam" ? request.beam : 1};
  auto evaluated = decode::evaluate_speaker_run(request.run_dir, request.split, request.checkpoint,
                                                request.data_dir, decoding);
  return {evaluated.score, evaluated.instructions_path, evaluated.r2r_path,
          evaluated.checkpoint_path, evaluated.checkpoint_iteration};
}

RunDecode decode_trained_run(const RunRequest& request,
                             const std::vector<data::Episode>& episodes) {
  if (request.decode == "pragmatic") return decode_pragmatic(request, episodes);
  agents::DecodeOptions decoding;
  decoding.mode = request.decode;
  decoding.beam_size = request.beam;
  decode::DecodedRun decoded =
      decode::decode_run(request.run_dir, episodes, request.checkpoint, request.data_dir,
                         request.connectivity_dir, true, request.ablate, decoding);
  RunDecode out;
  out.results = std::move(decoded.results);
  out.graphs = std::move(decoded.graphs);
  out.checkpoint_path = decoded.checkpoint_path;
  out.checkpoint_iteration = decoded.checkpoint_iteration;
  return out;
}

}  // namespace vln::tools
