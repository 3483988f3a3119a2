// `vln_sim candidates` input (a JSON list of {"scanId", "viewpointId", "viewIndex"}), answered on
// the checked-in six-panorama fixture graph (tests/fixtures/graph), as the tool does.
#include <memory>

#include "fuzz_common.hpp"
#include "vln/core/io.hpp"
#include "vln/graph/nav_graph.hpp"
#include "vln/sim/panorama.hpp"
#include "vln/sim/replay.hpp"
#include "vln/sim/simulator.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const vln::graph::NavGraphSet graphs(VLN_FUZZ_CONNECTIVITY);
  static const vln::sim::PanoramaCache panorama(
      std::make_shared<vln::sim::NavigableCache>(graphs, vln::sim::SimConfig{}));
  vln::fuzz::expect_data_error_at_most([&] {
    auto input = vln::io::parse_json(vln::fuzz::as_text(data, size), "fuzz_candidates.json");
    (void)vln::sim::candidate_lists(panorama, input, "fuzz_candidates.json").dump();
  });
  return 0;
}
