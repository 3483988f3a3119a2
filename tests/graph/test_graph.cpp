// graph unit tests on the 6-node fixture (tests/fixtures/graph, see its README for the layout).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <thread>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/graph/nav_graph.hpp"

namespace {

using vln::graph::format_js_number;
using vln::graph::NavGraphSet;
using vln::graph::read_connectivity;
using vln::graph::ScanGraph;

const std::string kFixtureDir = std::string(VLN_SOURCE_DIR) + "/tests/fixtures/graph";
const std::string kSixFile = kFixtureDir + "/six_connectivity.json";

TEST(JsNumber, MatchesJavaScriptToString) {
  EXPECT_EQ(format_js_number(0.0), "0");
  EXPECT_EQ(format_js_number(-0.0), "0");
  EXPECT_EQ(format_js_number(1.0), "1");
  EXPECT_EQ(format_js_number(-3.0), "-3");
  EXPECT_EQ(format_js_number(1.5), "1.5");
  EXPECT_EQ(format_js_number(-0.934268), "-0.934268");
  EXPECT_EQ(format_js_number(0.0000403454), "0.0000403454");
  EXPECT_EQ(format_js_number(0.000001), "0.000001");
  EXPECT_EQ(format_js_number(1.2602e-7), "1.2602e-7");
  EXPECT_EQ(format_js_number(-6.76606e-7), "-6.76606e-7");
  EXPECT_EQ(format_js_number(1e-7), "1e-7");
  EXPECT_EQ(format_js_number(1.5357383388956596), "1.5357383388956596");
  EXPECT_EQ(format_js_number(123456789012345680000.0), "123456789012345680000");
  EXPECT_EQ(format_js_number(1e21), "1e+21");
  EXPECT_EQ(format_js_number(2.5e22), "2.5e+22");
  EXPECT_EQ(format_js_number(100.0), "100");
  EXPECT_EQ(format_js_number(0.1), "0.1");
}

TEST(Connectivity, FixtureRoundTripIsByteIdentical) {
  ScanGraph g = read_connectivity(kSixFile, "six");
  EXPECT_EQ(vln::graph::write_connectivity(g.panoramas()), vln::io::read_file(kSixFile));
}

TEST(Connectivity, FixtureRecordsAndPositions) {
  ScanGraph g = read_connectivity(kSixFile, "six");
  ASSERT_EQ(g.size(), 6u);
  EXPECT_EQ(g.scan_id(), "six");
  EXPECT_EQ(g.included_count(), 5u);
  EXPECT_EQ(g.id(2), "a2");
  EXPECT_EQ(g.index("a4"), std::optional<std::size_t>(4));
  EXPECT_EQ(g.index("nope"), std::nullopt);
  EXPECT_THROW(g.index_or_throw("nope"), vln::DataError);
  EXPECT_EQ(g.position(2).x, 3.0);
  EXPECT_EQ(g.position(2).y, 4.0);
  EXPECT_EQ(g.position(4).z, 3.5);
  EXPECT_EQ(g.position_f(0).z, 1.5f);
  EXPECT_FALSE(g.included(5));
  ASSERT_TRUE(g.panorama(1).height.has_value());
  EXPECT_EQ(*g.panorama(1).height, 1e21);
}

TEST(Connectivity, EdgesNeedBothEndsIncluded) {
  ScanGraph g = read_connectivity(kSixFile, "six");
  EXPECT_EQ(g.edge_count(), 5u);  // a1-a5 dropped: a5 is excluded
  EXPECT_EQ(g.neighbors(0), (std::vector<std::uint32_t>{1, 2}));
  EXPECT_EQ(g.neighbors(1), (std::vector<std::uint32_t>{0, 2}));
  EXPECT_EQ(g.neighbors(2), (std::vector<std::uint32_t>{0, 1, 3, 4}));
  EXPECT_TRUE(g.neighbors(5).empty());
  EXPECT_TRUE(g.adjacent(2, 4));
  EXPECT_FALSE(g.adjacent(0, 3));
  EXPECT_FALSE(g.adjacent(1, 5));
  EXPECT_EQ(g.edge_length(0, 2), 5.0);
  EXPECT_EQ(g.edge_length(2, 4), 2.0);
}

TEST(ShortestPaths, HandComputedDistances) {
  ScanGraph g = read_connectivity(kSixFile, "six");
  EXPECT_EQ(g.distance(0, 0), 0.0);
  EXPECT_EQ(g.distance(0, 1), 3.0);
  EXPECT_EQ(g.distance(0, 2), 5.0);
  EXPECT_EQ(g.distance(0, 3), 8.0);
  EXPECT_EQ(g.distance(3, 0), 8.0);
  EXPECT_EQ(g.distance(0, 4), 7.0);
  EXPECT_EQ(g.distance(1, 3), 7.0);
  EXPECT_EQ(g.distance(3, 4), 5.0);
  EXPECT_EQ(g.distance(0, 5), std::numeric_limits<double>::infinity());
  EXPECT_EQ(g.distance(5, 5), 0.0);
  EXPECT_EQ(g.shortest_path(0, 3), (std::vector<std::uint32_t>{0, 2, 3}));
  EXPECT_EQ(g.shortest_path(1, 4), (std::vector<std::uint32_t>{1, 2, 4}));
  EXPECT_EQ(g.shortest_path(3, 3), (std::vector<std::uint32_t>{3}));
  EXPECT_TRUE(g.shortest_path(0, 5).empty());
  EXPECT_EQ(g.next_hop(0, 3), std::optional<std::uint32_t>(2));
  EXPECT_EQ(g.next_hop(3, 3), std::optional<std::uint32_t>(3));
  EXPECT_EQ(g.next_hop(4, 0), std::optional<std::uint32_t>(2));
  EXPECT_EQ(g.next_hop(0, 5), std::nullopt);
}

TEST(ShortestPaths, ConcurrentFirstUseIsSafe) {
  ScanGraph g = read_connectivity(kSixFile, "six");
  std::vector<std::thread> threads;
  std::vector<double> got(8);
  for (int t = 0; t < 8; ++t) threads.emplace_back([&, t] { got[t] = g.distance(0, 3); });
  for (auto& th : threads) th.join();
  for (double d : got) EXPECT_EQ(d, 8.0);
}

// Asymmetric pair b0 -> b1 and self-loop b2 (fixtures/graph/README.md): one warning per file
// naming the counts and the first offenders; distances are eval.py's undirected union.
TEST(IrregularEdges, WarnOnceAndUseTheUndirectedUnionForDistances) {
  std::vector<std::string> warnings;
  vln::log::set_sink([&](vln::log::Level level, const std::string& message) {
    if (level == vln::log::Level::Warn) warnings.push_back(message);
  });
  NavGraphSet set(kFixtureDir + "/asym");
  const ScanGraph& g = set.scan("asym");
  set.scan("asym");
  vln::log::set_sink(nullptr);
  ASSERT_EQ(warnings.size(), 1u);
  const std::string& w = warnings[0];
  EXPECT_NE(w.find(kFixtureDir + "/asym/asym_connectivity.json: 1 asymmetric unobstructed pair(s), "
                                 "first: b0 -> b1 is unobstructed, b1 -> b0 is not"),
            std::string::npos)
      << w;
  EXPECT_NE(w.find("1 self-loop(s), first: b2"), std::string::npos) << w;
  // networkx all_pairs_dijkstra_path_length on R2R's load_nav_graphs graph (assert disabled).
  EXPECT_EQ(g.distance(0, 1), 3.0);
  EXPECT_EQ(g.distance(1, 0), 3.0);
  EXPECT_EQ(g.distance(0, 2), 5.0);
  EXPECT_EQ(g.distance(1, 2), 4.0);
  EXPECT_EQ(g.distance(2, 2), 0.0);
  EXPECT_EQ(g.shortest_path(1, 0), (std::vector<std::uint32_t>{1, 0}));
  EXPECT_EQ(g.neighbors(2), (std::vector<std::uint32_t>{0, 1}));  // no self-loop
  EXPECT_EQ(g.edge_count(), 3u);

  // The distributed-style symmetric fixture warns nothing.
  vln::log::set_sink(
      [&](vln::log::Level, const std::string& message) { warnings.push_back(message); });
  read_connectivity(kSixFile, "six");
  vln::log::set_sink(nullptr);
  EXPECT_EQ(warnings.size(), 1u);
}

TEST(NavGraphSet, LoadsLazilyAndRejectsUnknownScans) {
  NavGraphSet set(kFixtureDir);
  EXPECT_EQ(set.scans(), (std::vector<std::string>{"six"}));
  EXPECT_TRUE(set.has_scan("six"));
  EXPECT_FALSE(set.has_scan("seven"));
  EXPECT_EQ(set.scan("six").size(), 6u);
  EXPECT_EQ(&set.scan("six"), &set.scan("six"));
  EXPECT_THROW(set.scan("seven"), vln::DataError);
  EXPECT_THROW(NavGraphSet("/nonexistent/dir"), vln::DataError);
}

TEST(NavGraphSet, ScanForBlamesTheNamingRecord) {
  NavGraphSet set(kFixtureDir);
  EXPECT_EQ(set.scan_for("six", "R2R_x.json", "entry 3").size(), 6u);
  try {
    set.scan_for("seven", "R2R_x.json", "entry 3 (path_id 9)");
    FAIL() << "expected DataError";
  } catch (const vln::DataError& e) {
    EXPECT_EQ(e.file(), "R2R_x.json");
    EXPECT_EQ(e.record(), "entry 3 (path_id 9)");
    EXPECT_EQ(e.field(), "scan");
    EXPECT_NE(std::string(e.what()).find("not in " + kFixtureDir + "/scans.txt"), std::string::npos)
        << e.what();
  }
  // Listed in scans.txt but without a connectivity file.
  const std::string dir = ::testing::TempDir() + "/vln_scan_for";
  std::filesystem::create_directories(dir);
  std::ofstream(dir + "/scans.txt") << "ghost\n";
  NavGraphSet ghosts(dir);
  try {
    ghosts.scan_for("ghost", "R2R_x.json", "instr_id 9_0");
    FAIL() << "expected DataError";
  } catch (const vln::DataError& e) {
    EXPECT_EQ(e.file(), "R2R_x.json");
    EXPECT_EQ(e.field(), "scan");
    EXPECT_NE(std::string(e.what()).find(dir + "/ghost_connectivity.json is missing"),
              std::string::npos)
        << e.what();
  }
}

// ---- error messages name the file, the record and the field --------------------------------

class BadConnectivity : public ::testing::Test {
 protected:
  std::string write(const std::string& text) {
    std::string dir = ::testing::TempDir();
    path_ = dir + "/bad_" + std::to_string(counter_++) + "_connectivity.json";
    std::ofstream(path_) << text;
    return path_;
  }
  std::string error_of(const std::string& text) {
    try {
      read_connectivity(write(text), "bad");
    } catch (const vln::DataError& e) {
      EXPECT_EQ(e.file(), path_);
      return std::string(e.what()) + " | record=" + e.record() + " | field=" + e.field();
    }
    ADD_FAILURE() << "no DataError for " << text;
    return "";
  }
  std::string path_;
  int counter_ = 0;
};

const char* kGoodRecord0 =
    R"({"image_id":"x0","pose":[1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1],"included":true,)"
    R"("visible":[false,false],"unobstructed":[false,true]})";

TEST_F(BadConnectivity, MissingField) {
  std::string err = error_of(std::string("[") + kGoodRecord0 +
                             R"(,{"image_id":"x1","included":true,"visible":[false,false],)"
                             R"("unobstructed":[true,false]}])");
  EXPECT_NE(err.find("record=record 1 (image_id x1)"), std::string::npos) << err;
  EXPECT_NE(err.find("field=pose"), std::string::npos) << err;
  EXPECT_NE(err.find("missing"), std::string::npos) << err;
}

TEST_F(BadConnectivity, WrongType) {
  std::string err =
      error_of(R"([{"image_id":"x0","pose":[1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1],"included":"yes",)"
               R"("visible":[false],"unobstructed":[false]}])");
  EXPECT_NE(err.find("field=included"), std::string::npos) << err;
  EXPECT_NE(err.find("expected a boolean, got a string"), std::string::npos) << err;
  err = error_of(R"([{"image_id":7}])");
  EXPECT_NE(err.find("record=record 0"), std::string::npos) << err;
  EXPECT_NE(err.find("field=image_id"), std::string::npos) << err;
}

TEST_F(BadConnectivity, PoseNotSixteenNumbers) {
  std::string err = error_of(
      R"([{"image_id":"x0","pose":[1,0,0],"included":true,"visible":[false],"unobstructed":[false]}])");
  EXPECT_NE(err.find("field=pose"), std::string::npos) << err;
  EXPECT_NE(err.find("16 numbers"), std::string::npos) << err;
  EXPECT_NE(err.find("got 3 elements"), std::string::npos) << err;
  err = error_of(R"([{"image_id":"x0","pose":[1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,"1"],"included":true,)"
                 R"("visible":[false],"unobstructed":[false]}])");
  EXPECT_NE(err.find("element 15"), std::string::npos) << err;
}

TEST_F(BadConnectivity, PoseBeyondFloatRangeIsRefused) {
  // 1e308 is a finite double but inf as MatterSim's float32 (and was written out as null).
  for (const char* value : {"1e308", "-3.5e38"}) {
    std::string err =
        error_of(std::string("[") + kGoodRecord0 + R"(,{"image_id":"x1","pose":[1,0,0,)" + value +
                 R"(,0,1,0,0,0,0,1,0,0,0,0,1],"included":true,)"
                 R"("visible":[false,false],"unobstructed":[true,false]}])");
    EXPECT_NE(err.find("record=record 1 (image_id x1)"), std::string::npos) << err;
    EXPECT_NE(err.find("field=pose"), std::string::npos) << err;
    EXPECT_NE(err.find("element 3: expected a finite number within float32 range"),
              std::string::npos)
        << err;
  }
}

TEST_F(BadConnectivity, ArrayLengthMustMatchRecordCount) {
  std::string err = error_of(std::string("[") + kGoodRecord0 +
                             R"(,{"image_id":"x1","pose":[1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1],)"
                             R"("included":true,"visible":[false,false],"unobstructed":[true]}])");
  EXPECT_NE(err.find("record=record 1 (image_id x1)"), std::string::npos) << err;
  EXPECT_NE(err.find("field=unobstructed"), std::string::npos) << err;
  EXPECT_NE(err.find("expected 2 entries"), std::string::npos) << err;
}

TEST_F(BadConnectivity, SyntaxErrorNamesLine) {
  try {
    read_connectivity(write("[\n{\"image_id\": }]"), "bad");
    FAIL() << "no error";
  } catch (const vln::DataError& e) {
    EXPECT_NE(std::string(e.what()).find("line 2"), std::string::npos) << e.what();
  }
}

}  // namespace
