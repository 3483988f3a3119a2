// vln_augment: Speaker-Follower's speaker-driven data augmentation (reference digest 5.4). A
// trained speaker run writes one instruction per path of an augmentation-paths file (the
// synthetic world's R2R_aug_paths.json, or a real R2R user's own paths file) into a new R2R file
// with its provenance beside it; a follower recipe then pre-trains on it (data.augmentation,
// train.pretrain_iters). Exit codes: 0 ok, 2 usage/data error, 1 internal error.
#include <CLI/CLI.hpp>
#include <iostream>

#include "common/cli_main.hpp"
#include "vln/core/log.hpp"
#include "vln/decode/speaker_run.hpp"

int main(int argc, char** argv) {
  CLI::App app{
      "Write one instruction per augmentation path with a trained speaker run (agent.kind "
      "speaker): the augmented training data of Speaker-Follower."};
  std::string speaker, paths, out, checkpoint = "best", decode = "greedy", log_level = "info";
  int beam = 1;
  bool overwrite = false, no_progress = false;
  app.add_option("--speaker", speaker, "Speaker run directory (vln_train with agent.kind speaker)")
      ->required();
  app.add_option("--paths", paths,
                 "R2R-format paths to describe (e.g. data/synthetic_r2r/R2R_aug_paths.json); "
                 "their instructions, if any, are ignored")
      ->required();
  app.add_option("--out", out, "Output R2R file (one instruction per path) + <out>.provenance.json")
      ->required();
  app.add_option("--checkpoint", checkpoint, "best | last | a checkpoint path")
      ->capture_default_str();
  app.add_option("--decode", decode, "greedy (the reference's literal speaker) | beam")
      ->check(CLI::IsMember({"greedy", "beam"}))
      ->capture_default_str();
  app.add_option("--beam", beam, "beam size with --decode beam")->check(CLI::Range(1, 100));
  app.add_flag("--overwrite", overwrite, "Replace an existing --out");
  app.add_flag("--no-progress", no_progress, "No progress bar");
  app.add_option("--log-level", log_level, "debug|info|warn|error|off")->capture_default_str();
  return vln::tools::parse_and_run(app, argc, argv, "vln_augment", [&] {
    vln::log::set_level(vln::log::parse_level(log_level, "--log-level"));
    vln::agents::DecodeOptions options{decode, decode == "beam" ? beam : 1};
    auto summary = vln::decode::augment_with_speaker(speaker, paths, out, checkpoint, options,
                                                     overwrite, !no_progress);
    std::cout << "wrote " << summary.paths << " instructions to " << summary.out_path
              << " (provenance " << summary.provenance_path << ")\n";
    return 0;
  });
}
