// Connectivity files (<scan>_connectivity.json) and scans.txt: parse, build the graph, and walk
// its shortest paths (the adjacency and Dijkstra run on whatever the file says).
#include "fuzz_common.hpp"
#include "vln/graph/nav_graph.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const vln::fuzz::ScratchFile file("connectivity.json");
  const auto& path = file.write(vln::fuzz::as_text(data, size));
  vln::fuzz::expect_data_error_at_most([&] {
    auto graph = vln::graph::read_connectivity(path, "fuzz_scan");
    if (graph.size() == 0) return;
    const std::size_t last = graph.size() - 1;
    (void)graph.distance(0, last);
    (void)graph.shortest_path(0, last);
    (void)graph.next_hop(last, 0);
    (void)graph.edge_count();
  });
  vln::fuzz::expect_data_error_at_most([&] { (void)vln::graph::read_scans_txt(path); });
  return 0;
}
