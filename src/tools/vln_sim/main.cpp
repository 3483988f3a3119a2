// vln_sim: command-line access to the simulator.
//   vln_sim replay --connectivity DIR --input FILE.json --output OUT.json
//                  [--width 640 --height 480 --vfov 60]
//   vln_sim candidates --connectivity DIR --input FILE.json --output OUT.json
#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>

#include "common/cli_main.hpp"
#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/geom/angles.hpp"
#include "vln/graph/nav_graph.hpp"
#include "vln/sim/panorama.hpp"
#include "vln/sim/replay.hpp"
#include "vln/sim/simulator.hpp"

int main(int argc, char** argv) {
  CLI::App app{"vln_sim: MatterSim-compatible simulator (discretized views, rendering off)"};
  app.require_subcommand(1);

  std::string connectivity = "connectivity", input, output;
  int width = 640, height = 480;
  double vfov_deg = 60.0;
  bool continuous = false;
  auto* replay = app.add_subcommand(
      "replay",
      "Replay scripted episodes. Input: a JSON list of {\"scanId\", \"viewpointId\", \"heading\", "
      "\"elevation\", \"actions\": [[index, heading, elevation], ...]} (radians). Output: the same "
      "list with \"states\": the state after newEpisode and after each action, with MatterSim "
      "field names (radians, metres); a rejected action gets \"error\" and the unchanged state.");
  replay
      ->add_option("--connectivity", connectivity,
                   "Directory with scans.txt and <scan>_connectivity.json")
      ->capture_default_str();
  replay->add_option("--input", input, "Episodes to replay (JSON)")->required();
  replay->add_option("--output", output, "Where to write the states (JSON)")->required();
  replay->add_option("--width", width, "Image width in pixels (sets the aspect ratio)")
      ->capture_default_str();
  replay->add_option("--height", height, "Image height in pixels")->capture_default_str();
  replay->add_option("--vfov", vfov_deg, "Vertical field of view in DEGREES")
      ->capture_default_str();
  replay->add_flag("--continuous", continuous,
                   "Continuous viewing angles instead of 30-degree views (default: discretized)");

  auto* candidates = app.add_subcommand(
      "candidates",
      "EnvDrop's panoramic candidates (r2r_src/env.py make_candidate, R2R settings: 640x480, "
      "vfov 60, discretized). Input: a JSON list of {\"scanId\", \"viewpointId\", "
      "\"viewIndex\" (0..35)}. Output: the same list with \"candidates\": [{\"viewpointId\", "
      "\"pointId\", \"idx\", \"heading\", \"elevation\", \"normalized_heading\", "
      "\"distance\"}, ...] in order of first discovery (sweep from view 0); heading is relative "
      "to the given view (normalized_heading - (viewIndex % 12) * 30 deg, not wrapped), "
      "elevation and normalized_heading are absolute, distance is EnvDrop's angular offset of "
      "the candidate in view pointId; all in radians. STOP is not listed.");
  candidates
      ->add_option("--connectivity", connectivity,
                   "Directory with scans.txt and <scan>_connectivity.json")
      ->capture_default_str();
  candidates->add_option("--input", input, "Viewpoints and views (JSON)")->required();
  candidates->add_option("--output", output, "Where to write the candidate lists (JSON)")
      ->required();

  return vln::tools::parse_and_run(app, argc, argv, "vln_sim", [&]() -> int {
    if (candidates->parsed()) {
      vln::graph::NavGraphSet graphs(connectivity);
      auto cache = std::make_shared<vln::sim::NavigableCache>(graphs, vln::sim::SimConfig{});
      const vln::sim::PanoramaCache panorama(cache);
      const auto queries = vln::io::read_json(input);
      const auto result = vln::sim::candidate_lists(panorama, queries, input);
      vln::io::write_file_atomic(output, result.dump(1) + "\n");
    }
    if (replay->parsed()) {
      vln::sim::SimConfig cfg;
      cfg.width = width;
      cfg.height = height;
      cfg.vfov = vln::geom::deg2rad(vfov_deg);
      cfg.discretized = !continuous;
      cfg.validate();
      vln::graph::NavGraphSet graphs(connectivity);
      auto cache = std::make_shared<vln::sim::NavigableCache>(graphs, cfg);
      const auto episodes = vln::io::read_json(input);
      const auto result = vln::sim::replay_episodes(cache, episodes, input);
      vln::io::write_file_atomic(output, result.dump(1) + "\n");
    }
    return 0;
  });
}
