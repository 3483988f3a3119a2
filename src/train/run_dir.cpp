#include "vln/train/run_dir.hpp"

#include "vln/agents/registry.hpp"
#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/train/checkpoint.hpp"
#include "vln/train/runtime.hpp"

namespace vln::train {

namespace {

std::string checkpoint_file(const std::string& run_dir, const std::string& checkpoint) {
  if (checkpoint.empty() || checkpoint == "best")
    return run_dir + "/checkpoints/best_val_unseen.pt";
  if (checkpoint == "last") return run_dir + "/checkpoints/last.pt";
  return checkpoint;
}

}  // namespace

LoadedRun load_run(const std::string& run_dir, const std::string& checkpoint,
                   const std::vector<std::string>& overrides) {
  const std::string recipe_path = run_dir + "/recipe.json";
  if (!io::exists(recipe_path))
    throw DataError(run_dir, "", "--run", "not a training run (no recipe.json)");
  recipe::Recipe recipe = recipe::load_recipe(recipe_path, overrides);
  agents::check_recipe(recipe);
  LoadedRun out;
  out.checkpoint_path = checkpoint_file(run_dir, checkpoint);
  if (!io::exists(out.checkpoint_path))
    throw DataError(out.checkpoint_path, "", "--checkpoint", "no such checkpoint");
  configure_runtime(recipe.threads);
  const torch::Device device = parse_device(recipe);
  out.workspace = std::make_unique<agents::Workspace>(
      recipe, run_dir + "/" + agents::tokenizer_file_name(recipe.tokenizer_kind));
  out.agent = agents::make_agent(*out.workspace, device);
  auto state = load_checkpoint(out.checkpoint_path, out.agent->signature(), out.agent->modules(),
                               {}, /*restore_rng=*/false);
  out.checkpoint_iteration = state.iteration;
  return out;
}

}  // namespace vln::train
