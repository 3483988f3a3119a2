#include "vln/decode/speaker_run.hpp"

#include <algorithm>
#include <set>

#include "vln/agents/decoding.hpp"
#include "vln/agents/registry.hpp"
#include "vln/core/error.hpp"
#include "vln/core/hash.hpp"
#include "vln/core/io.hpp"
#include "vln/data/dataset.hpp"
#include "vln/eval/bleu.hpp"
#include "vln/train/checkpoint.hpp"
#include "vln/train/provenance.hpp"
#include "vln/train/run_dir.hpp"
#include "vln/train/runtime.hpp"

namespace vln::decode {

using agents::describe_episodes;
using agents::one_episode_per_path;
using train::git_revision;
using train::load_run;
using train::LoadedRun;

using nlohmann::json;

namespace {

void require_speaker(const agents::Agent& agent, const std::string& run_dir) {
  if (agent.produces() != agents::Produces::kInstructions)
    throw DataError(run_dir, "", "--speaker",
                    "is a " + agent.kind() +
                        " run; instructions come from a speaker run "
                        "(agent.kind speaker)");
}

}  // namespace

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
  const auto score =
      eval::score_instructions(episodes, generated, out.instructions_path, split_file);
  out.bleu = 100 * score.bleu.bleu;
  out.unpenalized_bleu = 100 * score.bleu.unpenalized_bleu;
  out.paths_scored = static_cast<std::int64_t>(score.paths_scored);
  out.paths_skipped = static_cast<std::int64_t>(score.paths_skipped);
  out.score = score;
  out.checkpoint_path = run.checkpoint_path;
  out.checkpoint_iteration = run.checkpoint_iteration;
  return out;
}

AugmentationSummary augment_with_speaker(const std::string& run_dir, const std::string& paths_file,
                                         const std::string& out_path, const std::string& checkpoint,
                                         const agents::DecodeOptions& options, bool overwrite,
                                         bool progress) {
  if (!overwrite && io::exists(out_path))
    throw DataError(out_path, "", "--out", "exists (pass --overwrite to replace it)");
  auto paths = data::read_r2r(paths_file);
  if (paths.empty()) throw DataError(paths_file, "", "--paths", "no paths in the file");
  LoadedRun run = load_run(run_dir, checkpoint);
  require_speaker(*run.agent, run_dir);
  const auto routes = data::route_episodes(paths, "0");
  ProgressBar bar("augment", static_cast<std::int64_t>(routes.size()), "paths", progress);
  const auto generated =
      describe_episodes(*run.agent, routes,
                        static_cast<std::size_t>(run.workspace->recipe.batch_size), options, &bar);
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

}  // namespace vln::decode
