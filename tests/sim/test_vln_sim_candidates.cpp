// End-to-end test of `vln_sim candidates` on the line fixture world and (suite *R2R*) the real
// graphs: field names and values, errors with exit code 2.
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "../common/shared_data.hpp"
#include "vln/core/io.hpp"
#include "vln/geom/angles.hpp"
#include "vln/graph/nav_graph.hpp"
#include "vln/sim/panorama.hpp"

namespace {

const std::string kLine = std::string(VLN_SOURCE_DIR) + "/tests/fixtures/eval/world/connectivity";

int run(const std::string& args) {
  const std::string cmd = std::string(VLN_SIM_BINARY) + " " + args;
  const int status = std::system(cmd.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string temp_path(const std::string& name) {
  return ::testing::TempDir() + "/vln_sim_candidates_" + name;
}

nlohmann::json run_candidates(const std::string& connectivity, const nlohmann::json& input) {
  const std::string in = temp_path("in.json"), out = temp_path("out.json");
  std::ofstream(in) << input.dump();
  EXPECT_EQ(
      run("candidates --connectivity " + connectivity + " --input " + in + " --output " + out), 0);
  return vln::io::read_json(out);
}

// vpB of the line world (tests/fixtures/eval/README.md): E at 0 deg, C at 90 deg, A at 270 deg,
// discovered in that order, each best seen straight ahead on the horizon.
TEST(VlnSimCandidates, HandCheckedListsOnTheLineWorld) {
  const auto out = run_candidates(kLine, nlohmann::json::parse(R"([
    {"scanId": "line", "viewpointId": "vpB", "viewIndex": 13, "note": "kept"},
    {"scanId": "line", "viewpointId": "vpA", "viewIndex": 0}])"));
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0]["note"], "kept");
  const auto& b = out[0]["candidates"];
  ASSERT_EQ(b.size(), 3u);
  const char* ids[] = {"vpE", "vpC", "vpA"};
  const int points[] = {12, 15, 21};
  const double absolute[] = {0, 90, 270};
  for (int k = 0; k < 3; ++k) {
    SCOPED_TRACE(ids[k]);
    const auto& c = b[k];
    EXPECT_EQ(c.size(), 7u);
    EXPECT_EQ(c["viewpointId"], ids[k]);
    EXPECT_EQ(c["pointId"], points[k]);
    EXPECT_EQ(c["idx"], 1);
    EXPECT_NEAR(c["heading"].get<double>(), vln::geom::deg2rad(absolute[k] - 30), 1e-6);
    EXPECT_NEAR(c["normalized_heading"].get<double>(), vln::geom::deg2rad(absolute[k]), 1e-6);
    EXPECT_NEAR(c["elevation"].get<double>(), 0.0, 1e-12);
    EXPECT_NEAR(c["distance"].get<double>(), 0.0, 1e-6);
  }
  // vpA: only vpB at 90 deg (vpX is excluded), first seen from view 2 (looking down, 30 deg to
  // the right), best from view 15; relative to view 0 the heading equals the absolute one.
  const auto& a = out[1]["candidates"];
  ASSERT_EQ(a.size(), 1u);
  EXPECT_EQ(a[0]["viewpointId"], "vpB");
  EXPECT_EQ(a[0]["pointId"], 15);
  EXPECT_EQ(a[0]["heading"].get<double>(), a[0]["normalized_heading"].get<double>());
}

TEST(VlnSimCandidates, BadInputExitsWithCode2NamingFileEntryAndField) {
  const std::string in = temp_path("bad.json"), err = temp_path("err.txt");
  auto expect_error = [&](const std::string& text, const std::string& record,
                          const std::string& field) {
    std::ofstream(in) << text;
    EXPECT_EQ(run("candidates --connectivity " + kLine + " --input " + in + " --output " +
                  temp_path("unused.json") + " 2> " + err),
              2)
        << text;
    const std::string message = vln::io::read_file(err);
    EXPECT_NE(message.find(in), std::string::npos) << message;
    EXPECT_NE(message.find(record), std::string::npos) << message;
    EXPECT_NE(message.find("'" + field + "'"), std::string::npos) << message;
  };
  const std::string ok = R"({"scanId": "line", "viewpointId": "vpA", "viewIndex": 0}, )";
  expect_error("[" + ok + R"({"scanId": "line", "viewpointId": "vpA", "viewIndex": 36}])",
               "entry 1", "viewIndex");
  expect_error("[" + ok + R"({"scanId": "line", "viewpointId": "vpA", "viewIndex": 1.5}])",
               "entry 1", "viewIndex");
  expect_error(R"([{"scanId": "line", "viewpointId": "vpA"}])", "entry 0", "viewIndex");
  expect_error(R"([{"scanId": "line", "viewpointId": "vpX", "viewIndex": 0}])", "entry 0",
               "viewpointId");
  expect_error(R"([{"scanId": "nope", "viewpointId": "vpA", "viewIndex": 0}])", "entry 0",
               "scanId");
  expect_error(R"([{"viewpointId": "vpA", "viewIndex": 0}])", "entry 0", "scanId");
  std::ofstream(in) << R"({"scanId": "line"})";
  EXPECT_EQ(run("candidates --connectivity " + kLine + " --input " + in + " --output " +
                temp_path("unused.json") + " 2> /dev/null"),
            2);
  EXPECT_FALSE(vln::io::exists(temp_path("unused.json")));
  EXPECT_EQ(run("candidates --input " + in + " 2> /dev/null"), 2);  // --output missing
  EXPECT_EQ(run("candidates --help > /dev/null"), 0);
}

// Every 10th included viewpoint of every scan, from varying views: one candidate per graph
// neighbour (digest 1.5), and the library's lists, field by field.
TEST(VlnSimCandidatesR2R, RealGraphsMatchTheLibrary) {
  REQUIRE_SHARED_DATA();
  vln::graph::NavGraphSet graphs(vln::test::kSharedConnectivity);
  nlohmann::json input = nlohmann::json::array();
  for (const auto& scan : graphs.scans()) {
    const auto& g = graphs.scan(scan);
    for (std::size_t ix = 0; ix < g.size(); ix += 10)
      if (g.included(ix))
        input.push_back({{"scanId", scan}, {"viewpointId", g.id(ix)}, {"viewIndex", ix % 36}});
  }
  const auto out = run_candidates(vln::test::kSharedConnectivity, input);
  ASSERT_EQ(out.size(), input.size());
  vln::sim::PanoramaCache panorama(
      std::make_shared<vln::sim::NavigableCache>(graphs, vln::sim::SimConfig{}));
  for (std::size_t e = 0; e < out.size(); ++e) {
    const std::string scan = input[e]["scanId"];
    const auto& g = graphs.scan(scan);
    const std::size_t ix = g.index_or_throw(input[e]["viewpointId"]);
    const auto expected = panorama.candidates(scan, ix, input[e]["viewIndex"].get<int>());
    const auto& got = out[e]["candidates"];
    ASSERT_EQ(got.size(), g.neighbors(ix).size()) << scan << " " << g.id(ix);
    ASSERT_EQ(got.size(), expected.size());
    for (std::size_t k = 0; k < got.size(); ++k) {
      EXPECT_EQ(got[k]["viewpointId"], expected[k].viewpointId);
      EXPECT_EQ(got[k]["pointId"], expected[k].pointId);
      EXPECT_EQ(got[k]["idx"], expected[k].idx);
      EXPECT_EQ(got[k]["heading"].get<double>(), expected[k].heading);
      EXPECT_EQ(got[k]["elevation"].get<double>(), expected[k].elevation);
      EXPECT_EQ(got[k]["normalized_heading"].get<double>(), expected[k].normalized_heading);
      EXPECT_EQ(got[k]["distance"].get<double>(), expected[k].angular_distance);
    }
  }
}

}  // namespace
