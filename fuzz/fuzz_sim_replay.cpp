// `vln_sim replay` input (a JSON list of episodes with scripted actions), replayed on the
// checked-in six-panorama fixture graph (tests/fixtures/graph), as the tool does.
#include <memory>

#include "fuzz_common.hpp"
#include "vln/core/io.hpp"
#include "vln/graph/nav_graph.hpp"
#include "vln/sim/replay.hpp"
#include "vln/sim/simulator.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const vln::graph::NavGraphSet graphs(VLN_FUZZ_CONNECTIVITY);
  static const auto cache =
      std::make_shared<vln::sim::NavigableCache>(graphs, vln::sim::SimConfig{});
  vln::fuzz::expect_data_error_at_most([&] {
    auto input = vln::io::parse_json(vln::fuzz::as_text(data, size), "fuzz_replay.json");
    (void)vln::sim::replay_episodes(cache, input, "fuzz_replay.json").dump();
  });
  return 0;
}
