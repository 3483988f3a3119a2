// vln_world: build the synthetic world dataset, or compare a dataset's statistics with
// Matterport3D/R2R.
//   vln_world build --preset tiny|small|r2r|r2r_terse|r2r_styled|r2r_variants --seed N
//                   --out DIR [--threads T] [--dim D] [--force]
//     (a non-empty DIR is refused unless --force, which clears an earlier vln world first)
//   vln_world stats DIR [--against ../shared/data/connectivity]
// Exit codes: 0 ok, 2 bad arguments or data (the message names the file/flag), 1 internal error.
#include <CLI/CLI.hpp>
#include <charconv>
#include <cstdint>
#include <filesystem>
#include <iostream>
#include <limits>
#include <nlohmann/json.hpp>

#include "common/cli_main.hpp"
#include "common/cli_numbers.hpp"
#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/data/episode.hpp"
#include "vln/world/builder.hpp"

namespace fs = std::filesystem;

namespace {

std::vector<std::pair<std::string, vln::world::EpisodeStats>> split_stats(
    const std::string& connectivity, const std::vector<std::string>& dirs) {
  std::vector<std::pair<std::string, vln::world::EpisodeStats>> out;
  for (const char* split : {"train", "val_seen", "val_unseen", "test"}) {
    for (const std::string& dir : dirs) {
      std::string file = vln::data::split_file(dir, split);
      if (!vln::io::exists(file)) continue;
      out.emplace_back(split, vln::world::episode_stats(connectivity, {file}));
      break;
    }
  }
  return out;
}

// What a vln dataset directory may hold at its top level (docs/DESIGN.md section 1).
bool is_dataset_entry(const std::string& name) {
  static const char* const kNames[] = {"scans.txt", "world.json", "connectivity", "features",
                                       "scenes",    "previews",   "tokenizers"};
  for (const char* known : kNames)
    if (name == known) return true;
  return name.rfind("R2R_", 0) == 0 && name.size() > 9 &&
         name.compare(name.size() - 5, 5, ".json") == 0;
}

// Why `dir` may not be cleared by --force ("" if it may): only an earlier vln world - its
// world.json says so, or (a build that was stopped before writing world.json) it has scans.txt
// and nothing but dataset entries. Anything else may be someone's data.
std::string why_not_a_world(const fs::path& dir) {
  const fs::path info = dir / "world.json";
  if (fs::is_regular_file(info)) {
    const auto json = nlohmann::json::parse(vln::io::read_file(info.string()), nullptr, false);
    if (json.is_object() && json.value("generator", std::string()) == "vln_world") return "";
    return info.string() + " was not written by vln_world";
  }
  if (!fs::is_regular_file(dir / "scans.txt"))
    return "it has neither world.json nor scans.txt, so it is not a vln world";
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    if (!is_dataset_entry(name))
      return "'" + name +
             "' is not part of a vln dataset (expected only scans.txt, world.json, "
             "R2R_*.json, connectivity/, features/, scenes/, previews/, tokenizers/)";
  }
  return "";
}

// A build into an existing directory would mix old scans' files with the new ones: refuse a
// non-empty `out` unless --force, which clears it first (an earlier vln world only).
void prepare_output_dir(const std::string& out, bool force) {
  std::error_code ec;
  if (!fs::exists(out, ec)) return;
  if (!fs::is_directory(out, ec))
    throw vln::DataError(out, "", "--out", "exists and is not a directory");
  if (fs::is_empty(out, ec)) return;
  if (!force)
    throw vln::DataError(out, "", "--out",
                         "directory is not empty; use --force to clear it and build again (an "
                         "earlier vln world only), or choose another --out");
  const std::string why = why_not_a_world(out);
  if (!why.empty()) throw vln::DataError(out, "", "--force", "refusing to clear it: " + why);
  for (const auto& entry : fs::directory_iterator(out)) {
    fs::remove_all(entry.path(), ec);
    if (ec)
      throw vln::DataError(entry.path().string(), "", "--force",
                           "cannot remove it: " + ec.message());
  }
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "vln_world: synthetic VLN world builder (houses, panoramas, features, instructions)"};
  app.require_subcommand(1);
  std::string preset = "tiny", out_dir, log_level = "info", seed = "1";
  int threads = 0, dim = 0;
  bool no_progress = false, force = false;
  app.add_option("--log", log_level, "log level: debug|info|warn|error|off");
  CLI::App* build = app.add_subcommand("build", "generate a dataset directory");
  build
      ->add_option(
          "--preset", preset,
          "tiny (tests), small (quickstart), r2r (R2R-sized), or r2r with one factor changed: "
          "r2r_terse (instructions as sparing as R2R's), r2r_styled (lighting per house, spatial "
          "features), r2r_variants (r2r_styled and a look of its own for every object)")
      ->capture_default_str();
  build
      ->add_option("--seed", seed,
                   "world seed, 0..18446744073709551615 (same seed -> byte-identical files)")
      ->capture_default_str();
  build->add_option("--out", out_dir, "output dataset directory")->required();
  build->add_option("--threads", threads, "worker threads (0 = VLN_NUM_THREADS or all cores)");
  build->add_option("--dim", dim, "feature dimension (default 128, at most 512)");
  build->add_flag("--no-progress", no_progress, "no progress bar");
  build->add_flag("--force", force,
                  "build even if --out is not empty: clear it first (only an earlier vln world: "
                  "world.json from vln_world, or scans.txt and only dataset files)");

  std::string stats_dir, against;
  CLI::App* stats = app.add_subcommand("stats", "print graph and instruction statistics");
  stats->add_option("dir", stats_dir, "dataset directory (scans.txt, connectivity/, R2R_*.json)")
      ->required();
  stats->add_option("--against", against,
                    "reference connectivity dir, e.g. ../shared/data/connectivity (R2R files are "
                    "looked up in its parent and the parent's r2r/)");
  return vln::tools::parse_and_run(app, argc, argv, "vln_world", [&]() -> int {
    vln::log::set_level(vln::log::parse_level(log_level, "--log"));
    if (*build) {
      vln::world::WorldConfig config =
          vln::world::preset_config(preset, vln::tools::parse_u64(seed, "--seed"));
      config.threads = threads;
      config.progress = !no_progress;
      if (dim != 0) {
        if (dim < 1 || dim > 512)
          throw vln::DataError("--dim", "", "dim", "expected 1..512, got " + std::to_string(dim));
        config.features.dim = dim;
      }
      if (threads < 0) throw vln::DataError("--threads", "", "threads", "expected >= 0");
      prepare_output_dir(out_dir, force);
      vln::world::BuildSummary s = vln::world::build_world(config, out_dir);
      std::cout << "built " << s.scans << " scans, " << s.viewpoints << " viewpoints, paths train "
                << s.train_paths << " / val_seen " << s.val_seen_paths << " / val_unseen "
                << s.val_unseen_paths << " / test " << s.test_paths << ", augmentation paths "
                << s.aug_paths << ", " << s.rays << " rays in " << s.seconds << " s -> " << out_dir
                << "\n";
      return 0;
    }
    std::string connectivity = stats_dir + "/connectivity";
    if (!vln::io::exists(connectivity + "/scans.txt")) connectivity = stats_dir;
    vln::world::GraphStats ours = vln::world::graph_stats(connectivity);
    auto ours_splits = split_stats(connectivity, {stats_dir, stats_dir + "/r2r"});
    std::optional<vln::world::GraphStats> real;
    std::vector<std::pair<std::string, vln::world::EpisodeStats>> real_splits;
    if (!against.empty()) {
      real = vln::world::graph_stats(against);
      std::string parent = against + "/..";
      real_splits = split_stats(against, {parent + "/r2r", parent, against});
    }
    std::cout << vln::world::format_stats(ours, ours_splits, real, real_splits);
    return 0;
  });
}
