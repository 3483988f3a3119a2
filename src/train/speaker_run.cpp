#include "vln/agents/registry.hpp"
#include "vln/train/speaker_run.hpp"

#include <algorithm>
#include <set>

#include "vln/core/error.hpp"
#include "vln/core/hash.hpp"
#include "vln/core/io.hpp"
#include "vln/data/dataset.hpp"
#include "vln/eval/bleu.hpp"
#include "vln/train/checkpoint.hpp"
#include "vln/train/provenance.hpp"
#include "vln/train/runtime.hpp"

namespace vln::train {

using nlohmann::json;

namespace {

std::string checkpoint_file(const std::string& run_dir, const std::string& checkpoint) {
  if (checkpoint.empty() || checkpoint == "best") return run_dir + "/checkpoints/best_val_unseen.pt";
  if (checkpoint == "last") return run_dir + "/checkpoints/last.pt";
  return checkpoint;
}

void require_speaker(const agents::Agent& agent, const std::string& run_dir) {
  if (agent.produces() != agents::Produces::kInstructions)
    throw DataError(run_dir, "", "--speaker",
                    "is a " + agent.kind() + " run; instructions come from a speaker run "
                    "(agent.kind speaker)");
}

// An episode per path with no instruction: what the speaker describes.
std::vector<data::Episode> route_episodes(const std::vector<data::R2RPath>& paths) {
  std::vector<data::Episode> out;
  out.reserve(paths.size());
  for (const auto& p : paths) {
    data::Episode e;
    e.instr_id = std::to_string(p.path_id) + "_0";
    e.path_id = p.path_id;
    e.scan = p.scan;
    e.path = p.path;
    e.heading = p.heading;
    out.push_back(std::move(e));
  }
  return out;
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
  auto state = load_checkpoint(out.checkpoint_path, out.agent->signature(),
                               out.agent->modules(), {}, /*restore_rng=*/false);
  out.checkpoint_iteration = state.iteration;
  return out;
}

data::GeneratedInstructions describe_episodes(agents::Agent& speaker,
                                        const std::vector<data::Episode>& episodes,
                                        std::size_t batch_size,
                                        const agents::DecodeOptions& options, ProgressBar* bar) {
  data::GeneratedInstructions out;
  out.reserve(episodes.size());
  for (std::size_t begin = 0; begin < episodes.size(); begin += batch_size) {
    const std::size_t end = std::min(episodes.size(), begin + batch_size);
    std::vector<const data::Episode*> batch;
    for (std::size_t i = begin; i < end; ++i) batch.push_back(&episodes[i]);
    auto words = speaker.describe(batch, options);
    for (std::size_t i = begin; i < end; ++i)
      out.push_back({episodes[i].instr_id, std::move(words[i - begin])});
    if (bar) bar->tick(static_cast<std::int64_t>(end - begin));
  }
  return out;
}

std::vector<data::Episode> one_episode_per_path(const std::vector<data::Episode>& episodes) {
  std::vector<data::Episode> out;
  std::set<std::int64_t> seen;
  for (const auto& e : episodes)
    if (seen.insert(e.path_id).second) out.push_back(e);
  return out;
}

SpeakerEvaluation evaluate_speaker_run(const std::string& run_dir, const std::string& split,
                                       const std::string& checkpoint, const std::string& data_dir,
                                       const agents::DecodeOptions& options, bool progress) {
  std::vector<std::string> overrides;
  if (!data_dir.empty()) overrides.push_back("data.dir=" + json(data_dir).dump());
  LoadedRun run = load_run(run_dir, checkpoint, overrides);
  require_speaker(*run.agent, run_dir);
  const auto& ws = *run.workspace;
  data::Dataset dataset(ws.data_dir, ws.recipe.connectivity);
  const auto episodes = dataset.load_episodes(split);
  const auto routes = one_episode_per_path(episodes);
  ProgressBar bar("describe", static_cast<std::int64_t>(routes.size()), "routes", progress);
  const auto generated = describe_episodes(
      *run.agent, routes, static_cast<std::size_t>(ws.recipe.batch_size), options, &bar);
  bar.finish();

  SpeakerEvaluation out;
  std::string suffix = split;  // named by checkpoint and decoding, like results files
  if (checkpoint == "last")
    suffix += "_last";
  else if (!checkpoint.empty() && checkpoint != "best")
    suffix += "_custom";  // a checkpoint path: kept apart from the run's own
  if (options.mode == "beam") suffix += "_beam" + std::to_string(options.beam_size);
  out.instructions_path = run_dir + "/instructions_" + suffix + ".json";
  out.r2r_path = run_dir + "/R2R_" + suffix + "_speaker.json";
  const std::string split_file = dataset.split_path(split);
  data::save_generated_instructions(out.instructions_path, generated);
  data::save_generated_as_r2r(out.r2r_path, data::read_r2r(split_file), generated,
                              out.instructions_path, split_file);
  const auto score = eval::score_instructions(episodes, generated, out.instructions_path, split_file);
  out.bleu = 100 * score.bleu.bleu;
  out.unpenalized_bleu = 100 * score.bleu.unpenalized_bleu;
  out.paths_scored = static_cast<std::int64_t>(score.paths_scored);
  out.paths_skipped = static_cast<std::int64_t>(score.paths_skipped);
  out.score = score;
  out.checkpoint_path = run.checkpoint_path;
  out.checkpoint_iteration = run.checkpoint_iteration;
  return out;
}

AugmentationSummary augment_with_speaker(const std::string& run_dir,
                                         const std::string& paths_file,
                                         const std::string& out_path,
                                         const std::string& checkpoint,
                                         const agents::DecodeOptions& options, bool overwrite,
                                         bool progress) {
  if (!overwrite && io::exists(out_path))
    throw DataError(out_path, "", "--out", "exists (pass --overwrite to replace it)");
  auto paths = data::read_r2r(paths_file);
  if (paths.empty()) throw DataError(paths_file, "", "--paths", "no paths in the file");
  LoadedRun run = load_run(run_dir, checkpoint);
  require_speaker(*run.agent, run_dir);
  const auto routes = route_episodes(paths);
  ProgressBar bar("augment", static_cast<std::int64_t>(routes.size()), "paths", progress);
  const auto generated =
      describe_episodes(*run.agent, routes, static_cast<std::size_t>(run.workspace->recipe.batch_size),
                        options, &bar);
  bar.finish();
  AugmentationSummary out;
  out.paths = static_cast<std::int64_t>(paths.size());
  out.out_path = out_path;
  out.provenance_path = out_path + ".provenance.json";
  data::save_generated_as_r2r(out_path, paths, generated, run_dir, paths_file);
  json provenance = {{"speaker_run", run_dir},
                     {"checkpoint", run.checkpoint_path},
                     {"checkpoint_xxh64", hash::to_hex(hash::file_hash(run.checkpoint_path))},
                     {"checkpoint_iteration", run.checkpoint_iteration},
                     {"decode", options.mode},
                     {"beam_size", options.beam_size},
                     {"paths_file", paths_file},
                     {"paths_xxh64", hash::to_hex(hash::file_hash(paths_file))},
                     {"output_xxh64", hash::to_hex(hash::file_hash(out_path))},
                     {"paths", out.paths},
                     {"git_revision", git_revision()}};
  io::write_file_atomic(out.provenance_path, provenance.dump(2) + "\n");
  return out;
}

}  // namespace vln::train
