// graph tests on the real Matterport3D connectivity and R2R paths (../shared/data).
#include <gtest/gtest.h>

#include "../common/shared_data.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>
#include <nlohmann/json.hpp>
#include <string>

#include "vln/core/io.hpp"
#include "vln/graph/nav_graph.hpp"

namespace {

using vln::graph::NavGraphSet;
using vln::graph::ScanGraph;

const std::string kData = vln::test::kSharedData;
const std::string kConnectivity = vln::test::kSharedConnectivity;

TEST(RealConnectivity, EveryFileRoundTripsByteForByte) {
  REQUIRE_SHARED_DATA();
  NavGraphSet set(kConnectivity);
  ASSERT_EQ(set.scans().size(), 90u);
  std::size_t records = 0, included = 0, isolated = 0;
  for (const auto& scan : set.scans()) {
    const std::string file = kConnectivity + "/" + scan + "_connectivity.json";
    const ScanGraph& g = set.scan(scan);
    ASSERT_EQ(vln::graph::write_connectivity(g.panoramas()), vln::io::read_file(file)) << file;
    records += g.size();
    included += g.included_count();
    for (std::size_t i = 0; i < g.size(); ++i) {
      if (g.included(i) && g.neighbors(i).empty()) ++isolated;
      for (std::size_t j = 0; j < g.size(); ++j)  // the distributed matrices are symmetric
        ASSERT_EQ(g.panorama(i).unobstructed[j], g.panorama(j).unobstructed[i]) << scan;
    }
  }
  EXPECT_EQ(records, 10800u);
  EXPECT_EQ(included, 10567u);
  EXPECT_EQ(isolated, 8u);
}

// Reference values: stdlib-Python Dijkstra over R2R's load_nav_graphs weights (float64).
TEST(RealConnectivity, DistancesMatchPythonReference) {
  REQUIRE_SHARED_DATA();
  NavGraphSet set(kConnectivity);
  struct Case {
    const char *scan, *from, *to;
    double distance;
  };
  const Case cases[] = {
      {"17DRP5sb8fy", "10c252c90fa24ef3b698c6f54d984c5c", "db145474a5fa476d95c2cc7f09e7c83a",
       7.123780784854071},
      {"17DRP5sb8fy", "10c252c90fa24ef3b698c6f54d984c5c", "28db29e8c72c4a68bfdf5bb2b454443d",
       9.774928810315712},
      {"2azQ1b91cZZ", "3daad58ad53742038e50d62e91f84e7b", "93601781117e4358baeec8c478bd13e0",
       21.172263957247537},
      {"2azQ1b91cZZ", "3daad58ad53742038e50d62e91f84e7b", "a1c0980fcdd94ab7843fe9762e25aee6",
       43.113194621036584},
      {"zsNo4HB9uLZ", "213f4f2f0d204758bc51252aed60cf82", "2caadd7bc71c43d5ad10f4e7f10a3455",
       14.758060187312777},
      {"zsNo4HB9uLZ", "213f4f2f0d204758bc51252aed60cf82", "81dab76afc424a5b9ab7c7d2432c633f",
       7.784341987830786},
  };
  for (const auto& c : cases) {
    const ScanGraph& g = set.scan(c.scan);
    const auto a = g.index_or_throw(c.from), b = g.index_or_throw(c.to);
    EXPECT_NEAR(g.distance(a, b), c.distance, 1e-9) << c.scan << " " << c.from << " " << c.to;
    // The path we return is a real path whose length is the distance.
    auto path = g.shortest_path(a, b);
    ASSERT_GE(path.size(), 2u);
    double length = 0;
    for (std::size_t k = 1; k < path.size(); ++k) {
      ASSERT_TRUE(g.adjacent(path[k - 1], path[k]));
      length += g.edge_length(path[k - 1], path[k]);
    }
    EXPECT_NEAR(length, c.distance, 1e-9);
  }
  EXPECT_EQ(set.scan("17DRP5sb8fy").edge_count(), 83u);
  EXPECT_EQ(set.scan("2azQ1b91cZZ").edge_count(), 531u);
}

// R2R's stored `distance` is the walked length of `path` (rounded to centimetres). All but 8
// val_unseen paths are shortest paths in the distributed graphs (checked independently with a
// stdlib-Python Dijkstra); those 8 are longer than the shortest path.
TEST(RealConnectivity, R2RValUnseenPathsAreShortestPaths) {
  REQUIRE_SHARED_DATA();
  const std::string split = kData + "/r2r/R2R_val_unseen.json";
  if (!vln::io::exists(split)) GTEST_SKIP() << split << " not found";
  NavGraphSet set(kConnectivity);
  const nlohmann::json paths = vln::io::read_json(split);
  ASSERT_EQ(paths.size(), 783u);
  std::vector<std::int64_t> not_shortest;
  for (const auto& item : paths) {
    const auto path_id = item.at("path_id").get<std::int64_t>();
    const ScanGraph& g = set.scan(item.at("scan").get<std::string>());
    const auto& path = item.at("path");
    double walked = 0;
    for (std::size_t k = 1; k < path.size(); ++k) {
      const auto a = g.index_or_throw(path[k - 1].get<std::string>());
      const auto b = g.index_or_throw(path[k].get<std::string>());
      ASSERT_TRUE(g.adjacent(a, b)) << path_id;
      walked += g.edge_length(a, b);
    }
    EXPECT_NEAR(item.at("distance").get<double>(), walked, 0.005) << path_id;
    const auto start = g.index_or_throw(path.front().get<std::string>());
    const auto goal = g.index_or_throw(path.back().get<std::string>());
    const double shortest = g.distance(start, goal);
    EXPECT_LE(shortest, walked + 1e-9) << path_id;
    if (walked - shortest > 1e-6) {
      not_shortest.push_back(path_id);
      continue;
    }
    EXPECT_EQ(g.shortest_path(start, goal).size(), path.size()) << path_id;
  }
  std::sort(not_shortest.begin(), not_shortest.end());
  EXPECT_EQ(not_shortest,
            (std::vector<std::int64_t>{601, 1404, 2847, 3090, 3108, 5476, 6939, 7053}));
}

TEST(RealConnectivity, PathsAreShortestEverywhereOnOneScan) {
  REQUIRE_SHARED_DATA();
  NavGraphSet set(kConnectivity);
  const ScanGraph& g = set.scan("2azQ1b91cZZ");
  for (std::size_t a = 0; a < g.size(); a += 7) {
    for (std::size_t b = 0; b < g.size(); ++b) {
      const double d = g.distance(a, b);
      EXPECT_NEAR(d, g.distance(b, a), 1e-9);
      auto path = g.shortest_path(a, b);
      if (!std::isfinite(d)) {
        EXPECT_TRUE(path.empty());
        continue;
      }
      ASSERT_FALSE(path.empty());
      double length = 0;
      for (std::size_t k = 1; k < path.size(); ++k) length += g.edge_length(path[k - 1], path[k]);
      EXPECT_NEAR(length, d, 1e-9);
      if (a != b) {
        EXPECT_EQ(*g.next_hop(a, b), path[1]);
      }
    }
  }
}

}  // namespace
