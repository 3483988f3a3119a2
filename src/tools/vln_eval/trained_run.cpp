#include "extensions.hpp"
#include "vln/agents/recipe.hpp"
#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/train/decode.hpp"
#include "vln/train/trainer.hpp"

namespace vln::tools {

RunDataset trained_run_dataset(const std::string& run_dir) {
  const std::string recipe_path = run_dir + "/recipe.json";
  if (!io::exists(recipe_path))
    throw DataError(run_dir, "", "--run", "not a training run (no recipe.json)");
  const agents::Recipe recipe = agents::load_recipe(recipe_path);
  return {recipe.data_dir, recipe.connectivity};
}

RunDecode decode_trained_run(const RunRequest& request,
                             const std::vector<data::Episode>& episodes) {
  agents::DecodeOptions decoding;
  decoding.mode = request.decode;
  decoding.beam_size = request.beam;
  train::DecodedRun decoded =
      train::decode_run(request.run_dir, episodes, request.checkpoint, request.data_dir,
                        request.connectivity_dir, true, request.ablate, decoding);
  RunDecode out;
  out.results = std::move(decoded.results);
  out.graphs = std::move(decoded.graphs);
  out.checkpoint_path = decoded.checkpoint_path;
  out.checkpoint_iteration = decoded.checkpoint_iteration;
  return out;
}

}  // namespace vln::tools
