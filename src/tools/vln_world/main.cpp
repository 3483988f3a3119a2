// vln_world: build the synthetic world dataset, or compare a dataset's statistics with
// Matterport3D/R2R.
//   vln_world build --preset tiny|small|r2r --seed N --out DIR [--threads T] [--dim D]
//   vln_world stats DIR [--against ../shared/data/connectivity]
// Exit codes: 0 ok, 2 bad arguments or data (the message names the file/flag), 1 internal error.
#include <CLI/CLI.hpp>
#include <charconv>
#include <cstdint>
#include <iostream>
#include <limits>

#include "common/cli_main.hpp"
#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/data/episode.hpp"
#include "vln/world/builder.hpp"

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

// CLI11 reads unsigned options with strtoull, which wraps "-1" to 2^64-1 and saturates 2^64 without
// a word, so the seed is read as text and converted strictly here.
std::uint64_t parse_seed(const std::string& text) {
  std::uint64_t value = 0;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  if (text.empty() || ec != std::errc() || ptr != end)
    throw vln::DataError("--seed", "", "seed",
                         "expected a decimal integer 0.." +
                             std::to_string(std::numeric_limits<std::uint64_t>::max()) + ", got '" +
                             text + "'");
  return value;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "vln_world: synthetic VLN world builder (houses, panoramas, features, instructions)"};
  app.require_subcommand(1);
  std::string preset = "tiny", out_dir, log_level = "info", seed = "1";
  int threads = 0, dim = 0;
  bool no_progress = false;
  app.add_option("--log", log_level, "log level: debug|info|warn|error|off");
  CLI::App* build = app.add_subcommand("build", "generate a dataset directory");
  build->add_option("--preset", preset, "tiny (tests), small (quickstart) or r2r (R2R-sized)")
      ->capture_default_str();
  build
      ->add_option("--seed", seed,
                   "world seed, 0..18446744073709551615 (same seed -> byte-identical files)")
      ->capture_default_str();
  build->add_option("--out", out_dir, "output dataset directory")->required();
  build->add_option("--threads", threads, "worker threads (0 = VLN_NUM_THREADS or all cores)");
  build->add_option("--dim", dim, "feature dimension (default 128, at most 512)");
  build->add_flag("--no-progress", no_progress, "no progress bar");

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
      vln::world::WorldConfig config = vln::world::preset_config(preset, parse_seed(seed));
      config.threads = threads;
      config.progress = !no_progress;
      if (dim != 0) {
        if (dim < 1 || dim > 512)
          throw vln::DataError("--dim", "", "dim", "expected 1..512, got " + std::to_string(dim));
        config.features.dim = dim;
      }
      if (threads < 0) throw vln::DataError("--threads", "", "threads", "expected >= 0");
      vln::world::BuildSummary s = vln::world::build_world(config, out_dir);
      std::cout << "built " << s.scans << " scans, " << s.viewpoints << " viewpoints, paths train "
                << s.train_paths << " / val_seen " << s.val_seen_paths << " / val_unseen "
                << s.val_unseen_paths << " / test " << s.test_paths << ", " << s.rays << " rays in "
                << s.seconds << " s -> " << out_dir << "\n";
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
