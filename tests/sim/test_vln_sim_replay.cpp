// End-to-end test of `vln_sim replay` on real data and on the fixture graph. Expected states come
// from an independent stdlib-Python re-implementation of MatterSim's arithmetic (float32 emulated
// with struct), stored in tests/fixtures/graph/replay_expected.json.
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "vln/core/io.hpp"

namespace {

const std::string kData = VLN_SHARED_DATA;
const std::string kConnectivity = kData + "/connectivity";
const std::string kFixtureGraph = std::string(VLN_SOURCE_DIR) + "/tests/fixtures/graph";
const std::string kExpected =
    std::string(VLN_SOURCE_DIR) + "/tests/fixtures/graph/replay_expected.json";

int run(const std::string& args) {
  const std::string cmd = std::string(VLN_SIM_BINARY) + " " + args;
  const int status = std::system(cmd.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST(VlnSimReplayR2R, MatchesPythonReference) {
  if (!vln::io::exists(kConnectivity + "/scans.txt"))
    GTEST_SKIP() << "real data not found at " << kConnectivity;
  const nlohmann::json cases = vln::io::read_json(kExpected);
  nlohmann::json input = nlohmann::json::array();
  for (const auto& c : cases) input.push_back(c.at("input"));
  const std::string dir = ::testing::TempDir();
  const std::string in_path = dir + "/vln_sim_replay_in.json";
  const std::string out_path = dir + "/vln_sim_replay_out.json";
  std::ofstream(in_path) << input.dump();
  ASSERT_EQ(run("replay --connectivity " + kConnectivity + " --input " + in_path + " --output " +
                out_path + " --vfov 60"),
            0);
  const nlohmann::json out = vln::io::read_json(out_path);
  ASSERT_EQ(out.size(), cases.size());
  for (std::size_t e = 0; e < cases.size(); ++e) {
    const auto& expected = cases[e].at("expected");
    const auto& states = out[e].at("states");
    EXPECT_EQ(out[e].at("viewpointId"), cases[e]["input"]["viewpointId"]);
    ASSERT_EQ(states.size(), expected.size()) << "entry " << e;
    for (std::size_t k = 0; k < states.size(); ++k) {
      const auto& s = states[k];
      const auto& x = expected[k];
      SCOPED_TRACE("entry " + std::to_string(e) + " state " + std::to_string(k));
      EXPECT_EQ(s.contains("error"), x.at("error").get<bool>());
      EXPECT_EQ(s.at("scanId"), cases[e]["input"]["scanId"]);
      EXPECT_EQ(s.at("step"), x.at("step"));
      EXPECT_EQ(s.at("viewIndex"), x.at("viewIndex"));
      EXPECT_EQ(s.at("heading").get<double>(), x.at("heading").get<double>());
      EXPECT_EQ(s.at("elevation").get<double>(), x.at("elevation").get<double>());
      EXPECT_EQ(s.at("location").at("viewpointId"), x.at("viewpointId"));
      EXPECT_EQ(s.at("location").at("ix"), x.at("ix"));
      const auto& nav = s.at("navigableLocations");
      const auto& xnav = x.at("navigable");
      ASSERT_EQ(nav.size(), xnav.size());
      for (std::size_t n = 0; n < nav.size(); ++n) {
        EXPECT_EQ(nav[n].at("viewpointId"), xnav[n][0]);
        EXPECT_EQ(nav[n].at("ix"), xnav[n][1]);
        // float32 atan2 may differ by an ulp between libms; everything else is exact.
        EXPECT_NEAR(nav[n].at("rel_heading").get<double>(), xnav[n][2].get<double>(), 1e-6);
        EXPECT_EQ(nav[n].at("rel_elevation").get<double>(), xnav[n][3].get<double>());
        EXPECT_EQ(nav[n].at("rel_distance").get<double>(), xnav[n][4].get<double>());
      }
    }
  }
}

// Bad input on the checked-in six-panorama fixture graph: exit 2, naming the file, the entry and
// the field; no real data needed.
TEST(VlnSimReplay, MalformedInputExitsWithCode2) {
  const std::string dir = ::testing::TempDir();
  const std::string in_path = dir + "/vln_sim_bad_in.json";
  const std::string err_path = dir + "/vln_sim_bad_err.txt";
  std::ofstream(in_path) << R"([{"scanId": "six", "viewpointId": "nope", "heading": 0,
                                 "elevation": 0, "actions": []}])";
  EXPECT_EQ(run("replay --connectivity " + kFixtureGraph + " --input " + in_path + " --output " +
                dir + "/unused.json 2> " + err_path),
            2);
  const std::string err = vln::io::read_file(err_path);
  EXPECT_NE(err.find("entry 0"), std::string::npos) << err;
  EXPECT_NE(err.find("viewpointId"), std::string::npos) << err;
  EXPECT_NE(err.find(in_path), std::string::npos) << err;
  EXPECT_EQ(run("replay --input " + in_path + " 2> /dev/null"), 2);  // --output missing
  EXPECT_EQ(run("replay --help > /dev/null"), 0);
}

}  // namespace
