// Metrics on the hand-made `line` world (tests/fixtures/eval/README.md): exact values worked out
// by hand, validation errors, results I/O, reference agents.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/data/dataset.hpp"
#include "vln/eval/metrics.hpp"
#include "vln/eval/reference_agents.hpp"
#include "vln/eval/report.hpp"
#include "vln/eval/results.hpp"
#include "vln/graph/nav_graph.hpp"

namespace {

const std::string kWorld = std::string(VLN_SOURCE_DIR) + "/tests/fixtures/eval/world";
const std::string kHand = std::string(VLN_SOURCE_DIR) + "/tests/fixtures/eval/results_hand.json";

struct World {
  vln::data::Dataset dataset{kWorld};
  vln::graph::NavGraphSet graphs{dataset.connectivity_dir()};
  std::vector<vln::data::Episode> episodes = dataset.load_episodes("val_seen");
  vln::eval::Evaluator evaluator{graphs, episodes, "val_seen"};
};

std::string error_of(const World& w, const std::string& results_json) {
  try {
    w.evaluator.evaluate(vln::eval::parse_results(results_json, "r.json"), "r.json");
  } catch (const vln::DataError& e) {
    return e.what();
  }
  return "";
}

TEST(EvalMetrics, HandComputedEpisodes) {
  World w;
  auto report = w.evaluator.evaluate(vln::eval::read_results(kHand), kHand);
  ASSERT_EQ(report.episodes.size(), 3u);
  const auto& e1 = report.episodes[0];
  EXPECT_EQ(e1.instr_id, "1_0");
  EXPECT_EQ(e1.nav_error, 2.0);
  EXPECT_EQ(e1.oracle_error, 2.0);
  EXPECT_EQ(e1.trajectory_length, 4.0);
  EXPECT_EQ(e1.shortest_length, 6.0);
  EXPECT_EQ(e1.steps, 2);
  EXPECT_TRUE(e1.success);
  EXPECT_TRUE(e1.oracle_success);
  EXPECT_EQ(e1.spl, 1.0);  // S * l / max(TL, l) = 6 / 6
  EXPECT_DOUBLE_EQ(e1.ndtw, std::exp(-2.0 / 12.0));
  EXPECT_DOUBLE_EQ(e1.sdtw, std::exp(-2.0 / 12.0));
  const double pc1 = (3.0 + std::exp(-2.0 / 3.0)) / 4.0, epl1 = 6.0 * pc1;
  EXPECT_DOUBLE_EQ(e1.cls, pc1 * epl1 / (epl1 + std::abs(epl1 - 4.0)));

  const auto& e2 = report.episodes[1];  // E E B A B C C: repeats count in steps, not in nDTW
  EXPECT_EQ(e2.nav_error, 0.0);
  EXPECT_EQ(e2.oracle_error, 0.0);
  EXPECT_EQ(e2.trajectory_length, 8.0);
  EXPECT_EQ(e2.steps, 6);
  EXPECT_EQ(e2.spl, 0.5);
  EXPECT_DOUBLE_EQ(e2.ndtw, std::exp(-2.0 / 9.0));
  EXPECT_DOUBLE_EQ(e2.sdtw, std::exp(-2.0 / 9.0));
  EXPECT_DOUBLE_EQ(e2.cls, 0.5);  // PC 1, EPL 4, PL(Q) 8

  const auto& e3 = report.episodes[2];  // C B, away from F
  EXPECT_EQ(e3.nav_error, 8.0);
  EXPECT_EQ(e3.oracle_error, 6.0);
  EXPECT_FALSE(e3.success);
  EXPECT_FALSE(e3.oracle_success);
  EXPECT_EQ(e3.spl, 0.0);
  EXPECT_DOUBLE_EQ(e3.ndtw, std::exp(-10.0 / 9.0));
  EXPECT_EQ(e3.sdtw, 0.0);
  const double pc3 = (1.0 + std::exp(-2.0 / 3.0) + std::exp(-2.0)) / 3.0, epl3 = 6.0 * pc3;
  EXPECT_DOUBLE_EQ(e3.cls, pc3 * epl3 / (epl3 + std::abs(epl3 - 2.0)));

  const auto& s = report.summary;
  EXPECT_EQ(s.episodes, 3u);
  EXPECT_DOUBLE_EQ(s.nav_error, 10.0 / 3.0);
  EXPECT_DOUBLE_EQ(s.oracle_error, 8.0 / 3.0);
  EXPECT_DOUBLE_EQ(s.success_rate, 2.0 / 3.0);
  EXPECT_DOUBLE_EQ(s.oracle_rate, 2.0 / 3.0);
  EXPECT_DOUBLE_EQ(s.trajectory_length, 14.0 / 3.0);
  EXPECT_EQ(s.steps, 3.0);
  EXPECT_EQ(s.spl, 0.5);
  EXPECT_DOUBLE_EQ(s.ndtw, (e1.ndtw + e2.ndtw + e3.ndtw) / 3.0);
  EXPECT_DOUBLE_EQ(s.sdtw, (e1.ndtw + e2.ndtw) / 3.0);

  std::string table = vln::eval::format_table(report);
  EXPECT_NE(table.find("NE        3.3333"), std::string::npos) << table;
  EXPECT_NE(table.find("SR        0.6667"), std::string::npos) << table;
  std::string json = vln::eval::format_json(report);
  EXPECT_NE(json.find("\"success_rate\": 0.6666666666666666"), std::string::npos) << json;
  EXPECT_NE(json.find("\"instr_id\": \"3_0\""), std::string::npos);
  EXPECT_EQ(vln::eval::format_json(report, false).find("per_episode"), std::string::npos);
}

TEST(EvalMetrics, DtwBuildingBlocks) {
  World w;
  const auto& d = w.evaluator.distances("line");
  const auto& g = w.graphs.scan("line");
  auto ix = [&g](const char* id) { return static_cast<std::uint32_t>(g.index_or_throw(id)); };
  EXPECT_EQ(d(ix("vpE"), ix("vpF")), 10.0);
  EXPECT_TRUE(std::isinf(d(ix("vpA"), ix("vpX"))));  // excluded: no edges
  std::vector<std::uint32_t> q{ix("vpA"), ix("vpA"), ix("vpB"), ix("vpB"), ix("vpA")};
  EXPECT_EQ(vln::eval::remove_consecutive_repeats(q),
            (std::vector<std::uint32_t>{ix("vpA"), ix("vpB"), ix("vpA")}));
  std::vector<std::uint32_t> ref{ix("vpA"), ix("vpB"), ix("vpC"), ix("vpD")};
  EXPECT_EQ(vln::eval::dtw(ref, ref, d), 0.0);
  EXPECT_EQ(vln::eval::ndtw(ref, ref, d), 1.0);
  EXPECT_EQ(vln::eval::cls(ref, ref, d), 1.0);
  EXPECT_EQ(vln::eval::dtw({ix("vpA")}, ref, d), 0.0 + 2.0 + 4.0 + 6.0);
}

TEST(EvalMetrics, NumpyPairwiseSum) {
  // Fewer than 8 values: plain left-to-right sum.
  std::vector<double> few{0.1, 0.2, 0.3};
  EXPECT_EQ(vln::eval::numpy_sum(few.data(), few.size()), (0.1 + 0.2) + 0.3);
  // 16 values: 8 accumulators; a[0] and a[8] cancel in accumulator 0 before the ones are lost.
  std::vector<double> v{1e16, 1, 1, 1, 1, 1, 1, 1, -1e16, 1, 1, 1, 1, 1, 1, 1};
  EXPECT_EQ(vln::eval::numpy_sum(v.data(), v.size()), 14.0);
  // Above 128 values: halves split at a multiple of 8, each half summed recursively.
  std::vector<double> big(300);
  for (std::size_t i = 0; i < big.size(); ++i) big[i] = 0.1 * static_cast<double>(i % 7);
  EXPECT_EQ(vln::eval::numpy_sum(big.data(), 300),
            vln::eval::numpy_sum(big.data(), 144) + vln::eval::numpy_sum(big.data() + 144, 156));
  EXPECT_TRUE(std::isnan(vln::eval::numpy_mean({})));
  EXPECT_EQ(vln::eval::numpy_mean({1.0, 2.0, 4.0}), 7.0 / 3.0);
}

TEST(EvalValidation, ErrorsNameEntryFieldAndProblem) {
  World w;
  const std::string ok1 = R"({"instr_id": "1_0", "trajectory": [["vpA", 0, 0]]})";
  const std::string ok2 = R"({"instr_id": "2_0", "trajectory": [["vpE", 0, 0]]})";
  const std::string ok3 = R"({"instr_id": "3_0", "trajectory": [["vpC", 0, 0]]})";
  EXPECT_EQ(error_of(w, "[" + ok1 + "," + ok2 + "," + ok3 + "]"), "");

  std::string e = error_of(w, "[" + ok1 + "]");
  EXPECT_NE(e.find("missing 2 of 3 instruction ids"), std::string::npos) << e;
  EXPECT_NE(e.find("(first: 2_0, 3_0)"), std::string::npos) << e;

  e = error_of(w,
               "[" + ok1 + "," + ok2 + R"(, {"instr_id": "3_0", "trajectory": [["vpD", 0, 0]]}])");
  EXPECT_NE(e.find("entry 2 (instr_id 3_0)"), std::string::npos) << e;
  EXPECT_NE(e.find("trajectory[0]"), std::string::npos) << e;
  EXPECT_NE(e.find("expected the episode's start viewpoint vpC, got vpD"), std::string::npos) << e;

  e = error_of(w,
               "[" + ok1 + "," + ok2 +
                   R"(, {"instr_id": "3_0", "trajectory": [["vpC", 0, 0], ["nowhere", 0, 0]]}])");
  EXPECT_NE(e.find("trajectory[1]"), std::string::npos) << e;
  EXPECT_NE(e.find("unknown viewpoint nowhere"), std::string::npos) << e;

  e = error_of(
      w,
      "[" + ok1 + "," + ok2 +
          R"(, {"instr_id": "3_0", "trajectory": [["vpC", 0, 0], ["vpC", 1, 0], ["vpA", 0, 0]]}])");
  EXPECT_NE(e.find("trajectory[2]"), std::string::npos) << e;
  EXPECT_NE(e.find("vpA is not adjacent to the previous viewpoint vpC"), std::string::npos) << e;

  // The excluded panorama is never adjacent, though its file entry says unobstructed.
  e = error_of(w, R"([{"instr_id": "1_0", "trajectory": [["vpA", 0, 0], ["vpX", 0, 0]]}, )" + ok2 +
                      "," + ok3 + "]");
  EXPECT_NE(e.find("vpX is not adjacent"), std::string::npos) << e;

  // Jumps are allowed on request; they are scored with graph distances.
  auto jumps = vln::eval::parse_results(
      "[" + ok1 + "," + ok2 +
          R"(, {"instr_id": "3_0", "trajectory": [["vpC", 0, 0], ["vpF", 0, 0]]}])",
      "j");
  vln::eval::EvalOptions lax;
  lax.require_edges = false;
  auto report = w.evaluator.evaluate(jumps, "j", lax);
  EXPECT_EQ(report.episodes[2].trajectory_length, 6.0);
  EXPECT_TRUE(report.episodes[2].success);

  // Extra ids are ignored, duplicates scored once (the first).
  auto dup = vln::eval::parse_results(
      "[" + ok1 + "," + ok2 + "," + ok3 +
          R"(, {"instr_id": "99_0", "trajectory": [["q", 0, 0]]}, )" +
          R"({"instr_id": "3_0", "trajectory": [["vpC", 0, 0], ["vpD", 0, 0]]}])",
      "d");
  report = w.evaluator.evaluate(dup, "d");
  EXPECT_EQ(report.extra_ids, 1u);
  EXPECT_EQ(report.duplicate_ids, 1u);
  EXPECT_EQ(report.episodes[2].steps, 0);
}

// val_unseen of the line world: path 4 (A B E) has 3 instructions, path 5 (F D C) has 4, like
// val_seen path 757. The official eval.py scores 4_0..2 and 5_0..2 only.
TEST(EvalMetrics, OfficialRuleScoresInstructionsZeroToTwoOfEachPath) {
  vln::data::Dataset dataset{kWorld};
  vln::graph::NavGraphSet graphs{dataset.connectivity_dir()};
  const auto episodes = dataset.load_episodes("val_unseen");
  ASSERT_EQ(episodes.size(), 7u);
  vln::eval::Evaluator evaluator{graphs, episodes, "R2R_val_unseen.json"};
  // Every episode stays at its start (NE 4 on path 4, 6 on path 5) except 5_3, which walks
  // to the goal: scoring it or not changes NE.
  auto results = vln::eval::stop_agent(episodes);
  ASSERT_EQ(results[6].instr_id, "5_3");
  results[6] = vln::eval::shortest_agent({episodes[6]}, graphs)[0];

  auto official = evaluator.evaluate(results, "r.json");
  EXPECT_EQ(official.instructions, vln::eval::InstructionRule::kOfficial);
  ASSERT_EQ(official.episodes.size(), 6u);
  EXPECT_EQ(official.summary.episodes, 6u);
  EXPECT_EQ(official.unscored_instructions, 1u);
  EXPECT_EQ(official.unscored_results, 1u);
  EXPECT_EQ(official.extra_ids, 0u);  // 5_3 is the split's, not an unknown id
  EXPECT_EQ(official.summary.nav_error, 5.0);
  EXPECT_EQ(official.episodes[5].instr_id, "5_2");
  EXPECT_EQ(official.episodes[5].episode_index, 5u);
  const std::string json = vln::eval::format_json(official, false);
  EXPECT_NE(json.find("\"instructions\": \"official\""), std::string::npos) << json;
  EXPECT_NE(json.find("\"unscored_instructions\": 1"), std::string::npos) << json;
  EXPECT_NE(vln::eval::format_table(official).find("6 episodes (instructions <path_id>_0..2"),
            std::string::npos);

  vln::eval::EvalOptions all;
  all.instructions = vln::eval::InstructionRule::kAll;
  auto every = evaluator.evaluate(results, "r.json", all);
  ASSERT_EQ(every.episodes.size(), 7u);
  EXPECT_EQ(every.unscored_instructions, 0u);
  EXPECT_DOUBLE_EQ(every.summary.nav_error, (3 * 4.0 + 3 * 6.0 + 0.0) / 7.0);
  EXPECT_EQ(every.summary.success_rate, 1.0 / 7.0);
  EXPECT_NE(vln::eval::format_table(every).find("7 episodes (every instruction of the split)"),
            std::string::npos);

  // Without 5_3: fine by the official rule, missing with every instruction.
  results.pop_back();
  EXPECT_EQ(evaluator.evaluate(results, "r.json").episodes.size(), 6u);
  try {
    evaluator.evaluate(results, "r.json", all);
    ADD_FAILURE() << "5_3 is missing";
  } catch (const vln::DataError& e) {
    EXPECT_NE(std::string(e.what()).find("missing 1 of 7 instruction ids"), std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("5_3"), std::string::npos) << e.what();
  }
  // Without 5_2: missing by either rule.
  results.pop_back();
  EXPECT_THROW(evaluator.evaluate(results, "r.json"), vln::DataError);
}

std::string constructor_error(const vln::graph::NavGraphSet& graphs,
                              const std::vector<vln::data::Episode>& episodes) {
  try {
    vln::eval::Evaluator evaluator{graphs, episodes, "R2R_x.json"};
  } catch (const vln::DataError& e) {
    return e.what();
  }
  return "";
}

// An episode that starts at (or passes) an excluded viewpoint is the split's fault: the error
// names the split file, the instruction, path[k] and the connectivity file - never a results
// file, which is not even read.
TEST(EvalValidation, ExcludedViewpointInAPathBlamesTheSplit) {
  World w;
  vln::data::Episode bad = w.episodes[0];
  bad.instr_id = "9_0";
  bad.path = {"vpX", "vpA", "vpB"};
  std::string e = constructor_error(w.graphs, {w.episodes[0], bad});
  EXPECT_EQ(e.rfind("R2R_x.json: instr_id 9_0: field 'path[0]': viewpoint vpX is excluded", 0), 0u)
      << e;
  EXPECT_NE(e.find("line_connectivity.json"), std::string::npos) << e;
  bad.path = {"vpA", "vpX", "vpB"};
  e = constructor_error(w.graphs, {bad});
  EXPECT_NE(e.find("field 'path[1]': viewpoint vpX is excluded"), std::string::npos) << e;
  bad.path = {"vpA", "vpQ"};
  e = constructor_error(w.graphs, {bad});
  EXPECT_NE(e.find("field 'path[1]': viewpoint vpQ is not in scan line"), std::string::npos) << e;
}

// A goal in another connected component than the start: the split's fault, named with the
// connectivity file, whatever the results say.
TEST(EvalValidation, UnreachableGoalBlamesTheSplit) {
  namespace fs = std::filesystem;
  const fs::path dir =
      fs::temp_directory_path() / ("vln_eval_islands_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  vln::io::write_file_atomic((dir / "scans.txt").string(), "islands\n");
  const std::string pose0 = "[1,0,0,0,0,1,0,0,0,0,1,1.5,0,0,0,1]";
  const std::string pose1 = "[1,0,0,9,0,1,0,0,0,0,1,1.5,0,0,0,1]";
  vln::io::write_file_atomic(
      (dir / "islands_connectivity.json").string(),
      R"([{"image_id":"p","pose":)" + pose0 +
          R"(,"included":true,"visible":[false,false],"unobstructed":[false,false],"height":1.5},)" +
          R"({"image_id":"q","pose":)" + pose1 +
          R"(,"included":true,"visible":[false,false],"unobstructed":[false,false],"height":1.5}])");
  vln::graph::NavGraphSet graphs{dir.string()};
  vln::data::Episode island;
  island.instr_id = "1_0";
  island.scan = "islands";
  island.path = {"p", "q"};
  vln::eval::Evaluator evaluator{graphs, {island}, "R2R_islands.json"};
  try {
    evaluator.evaluate(
        vln::eval::parse_results(R"([{"instr_id": "1_0", "trajectory": [["p", 0, 0]]}])", "r.json"),
        "r.json");
    ADD_FAILURE() << "q cannot be reached from p";
  } catch (const vln::DataError& e) {
    const std::string what = e.what();
    EXPECT_EQ(
        what.rfind("R2R_islands.json: instr_id 1_0: field 'path': the goal q cannot be reached "
                   "from the start p",
                   0),
        0u)
        << what;
    EXPECT_NE(what.find("islands_connectivity.json"), std::string::npos) << what;
  }
  fs::remove_all(dir);
}

TEST(EvalResults, ParseErrors) {
  auto error_of_parse = [](const std::string& text) -> std::string {
    try {
      vln::eval::parse_results(text, "r.json");
    } catch (const vln::DataError& e) {
      return e.what();
    }
    return "";
  };
  std::string e =
      error_of_parse("[\n {\"instr_id\": \"1_0\",\n  \"trajectory\": [[\"a\", 0, 0]]\n ");
  EXPECT_NE(e.find("r.json: line 4 column 2: malformed JSON"), std::string::npos) << e;
  e = error_of_parse(R"({"instr_id": "1_0"})");
  EXPECT_NE(e.find("expected a list"), std::string::npos) << e;
  e = error_of_parse(R"([{"trajectory": [["a", 0, 0]]}])");
  EXPECT_NE(e.find("entry 0: field 'instr_id': missing"), std::string::npos) << e;
  e = error_of_parse(R"([{"instr_id": 7, "trajectory": [["a", 0, 0]]}])");
  EXPECT_NE(e.find("field 'instr_id': expected a string"), std::string::npos) << e;
  e = error_of_parse(R"([{"instr_id": "1_0"}])");
  EXPECT_NE(e.find("entry 0 (instr_id 1_0): field 'trajectory': missing"), std::string::npos) << e;
  e = error_of_parse(R"([{"instr_id": "1_0", "trajectory": "a"}])");
  EXPECT_NE(e.find("field 'trajectory': expected a list"), std::string::npos) << e;
  e = error_of_parse(R"([{"instr_id": "1_0", "trajectory": []}])");
  EXPECT_NE(e.find("empty"), std::string::npos) << e;
  e = error_of_parse(R"([{"instr_id": "1_0", "trajectory": [["a", 0, 0], ["b", "x", 0]]}])");
  EXPECT_NE(e.find("field 'trajectory[1][1]': expected a number"), std::string::npos) << e;
  e = error_of_parse(R"([{"instr_id": "1_0", "trajectory": [["a", 0]]}])");
  EXPECT_NE(e.find("field 'trajectory[0]': expected [viewpoint, heading, elevation]"),
            std::string::npos)
      << e;
  e = error_of_parse(R"([3])");
  EXPECT_NE(e.find("entry 0: expected an object"), std::string::npos) << e;
}

TEST(EvalResults, WriteMatchesPythonJsonDump) {
  std::vector<vln::eval::AgentResult> r{
      {"1_0", {{"vpA", 1.5707963267948966, 0.0}, {"vpB", 3.0, -0.5235987755982988}}},
      {"2_0", {{"vp\"E", 1e-05, 0.0}}}};
  EXPECT_EQ(vln::eval::write_results(r),
            R"([{"instr_id": "1_0", "trajectory": [["vpA", 1.5707963267948966, 0.0], )"
            R"(["vpB", 3.0, -0.5235987755982988]]}, {"instr_id": "2_0", "trajectory": )"
            R"([["vp\"E", 1e-05, 0.0]]}])");
  auto back = vln::eval::parse_results(vln::eval::write_results(r), "rt");
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[0].trajectory[1].elevation, -0.5235987755982988);
  EXPECT_EQ(back[1].trajectory[0].viewpoint, "vp\"E");
  // The hand fixture (written by Python's json.dump) round-trips byte for byte.
  std::string text = vln::io::read_file(kHand);
  EXPECT_EQ(vln::eval::write_results(vln::eval::parse_results(text, kHand)), text);
}

TEST(ReferenceAgents, ShortestStopAndRandomOnFixture) {
  World w;
  auto shortest = vln::eval::shortest_agent(w.episodes, w.graphs);
  ASSERT_EQ(shortest.size(), 3u);
  ASSERT_EQ(shortest[0].trajectory.size(), 4u);
  EXPECT_EQ(shortest[0].trajectory[3].viewpoint, "vpD");
  EXPECT_DOUBLE_EQ(shortest[0].trajectory[1].heading, 1.5707963267948966);  // moving +x
  auto s = w.evaluator.evaluate(shortest, "shortest").summary;
  EXPECT_EQ(s.success_rate, 1.0);
  EXPECT_EQ(s.nav_error, 0.0);
  EXPECT_EQ(s.spl, 1.0);
  EXPECT_EQ(s.ndtw, 1.0);
  EXPECT_EQ(s.cls, 1.0);

  auto stop = w.evaluator.evaluate(vln::eval::stop_agent(w.episodes), "stop").summary;
  EXPECT_DOUBLE_EQ(stop.nav_error, (6.0 + 4.0 + 6.0) / 3.0);
  EXPECT_EQ(stop.success_rate, 0.0);
  EXPECT_EQ(stop.trajectory_length, 0.0);
  EXPECT_EQ(stop.steps, 0.0);

  auto r1 = vln::eval::random_agent(w.episodes, w.graphs, 7);
  auto r2 = vln::eval::random_agent(w.episodes, w.graphs, 7);
  EXPECT_EQ(vln::eval::write_results(r1), vln::eval::write_results(r2));
  for (const auto& r : r1) {
    EXPECT_LE(r.trajectory.size(), 31u);
    EXPECT_GE(r.trajectory.size(), 6u);  // at least the 5 forward steps or turns
  }
  auto scored = w.evaluator.evaluate(r1, "random");  // moves only along edges
  EXPECT_EQ(scored.episodes.size(), 3u);
}

// Worked out by hand on the line fixture (README there): 30-degree views, horizontal field of
// view 75.2 degrees (640 x 480 at vfov 60), so a neighbour is in view within 37.6 degrees.
TEST(ReferenceAgents, TeacherActsOutTheLowLevelTeacher) {
  World w;
  const double kPi = 3.141592653589793, east = kPi / 2, south = kPi;
  auto teacher = vln::eval::teacher_agent(w.episodes, w.graphs);
  ASSERT_EQ(teacher.size(), 3u);
  // 1: A -> D facing east: the next hop is always dead ahead, three forwards, then stop.
  ASSERT_EQ(teacher[0].trajectory.size(), 4u);
  const char* straight[] = {"vpA", "vpB", "vpC", "vpD"};
  for (std::size_t k = 0; k < 4; ++k) {
    EXPECT_EQ(teacher[0].trajectory[k].viewpoint, straight[k]);
    EXPECT_DOUBLE_EQ(teacher[0].trajectory[k].heading, east);
  }
  // 2: E -> C facing south: forward to B; C is 90 degrees to the left: three 30-degree left
  // turns recorded in place (after two, C is exactly 30 degrees off centre, which in MatterSim's
  // float32 maths is still "more than 30": the teacher turns once more), then forward to C.
  const double turned[] = {south, south, south - kPi / 6, south - kPi / 3, east, east};
  const char* around[] = {"vpE", "vpB", "vpB", "vpB", "vpB", "vpC"};
  ASSERT_EQ(teacher[1].trajectory.size(), 6u);
  for (std::size_t k = 0; k < 6; ++k) {
    EXPECT_EQ(teacher[1].trajectory[k].viewpoint, around[k]) << k;
    EXPECT_NEAR(teacher[1].trajectory[k].heading, turned[k], 1e-12) << k;
  }
  // 3: C -> F facing north: three right turns, then D and F straight ahead.
  const char* right[] = {"vpC", "vpC", "vpC", "vpC", "vpD", "vpF"};
  ASSERT_EQ(teacher[2].trajectory.size(), 6u);
  for (std::size_t k = 0; k < 6; ++k) {
    EXPECT_EQ(teacher[2].trajectory[k].viewpoint, right[k]) << k;
    EXPECT_NEAR(teacher[2].trajectory[k].heading, std::min(k, std::size_t{3}) * kPi / 6, 1e-12)
        << k;
  }
  auto full = w.evaluator.evaluate(teacher, "teacher").summary;
  EXPECT_EQ(full.success_rate, 1.0);
  EXPECT_EQ(full.nav_error, 0.0);
  EXPECT_DOUBLE_EQ(full.trajectory_length, (6.0 + 4.0 + 6.0) / 3.0);

  // One action each: A -> B (4 m short, fails), E -> B (2 m short, inside 3 m), C turns.
  auto one = w.evaluator.evaluate(vln::eval::teacher_agent(w.episodes, w.graphs, 1), "t1").summary;
  EXPECT_DOUBLE_EQ(one.success_rate, 1.0 / 3.0);
  EXPECT_DOUBLE_EQ(one.nav_error, (4.0 + 2.0 + 6.0) / 3.0);
  // No budget: the stop agent.
  EXPECT_EQ(vln::eval::write_results(vln::eval::teacher_agent(w.episodes, w.graphs, 0)),
            vln::eval::write_results(vln::eval::stop_agent(w.episodes)));
  EXPECT_THROW(vln::eval::teacher_agent(w.episodes, w.graphs, -1), vln::DataError);
}

}  // namespace

// A run's results are named by the checkpoint that made them; one from elsewhere has no name.
TEST(EvalResults, RunResultsAreNamedByCheckpoint) {
  const auto run =
      std::filesystem::temp_directory_path() / ("vln_results_names_" + std::to_string(::getpid()));
  std::filesystem::create_directories(run / "checkpoints");
  const std::string r = run.string();
  using vln::eval::run_results_path;
  EXPECT_EQ(run_results_path(r, "val_unseen", "best", ""), r + "/results_val_unseen.json");
  EXPECT_EQ(run_results_path(r, "val_unseen", "", ""), r + "/results_val_unseen.json");
  EXPECT_EQ(run_results_path(r, "val_unseen", r + "/checkpoints/best_val_unseen.pt", ""),
            r + "/results_val_unseen.json");
  EXPECT_EQ(run_results_path(r, "test", "last", "vision"), r + "/results_test_last_no_vision.json");
  EXPECT_EQ(run_results_path(r, "test", r + "/./checkpoints/last.pt", ""),
            r + "/results_test_last.json");
  EXPECT_EQ(run_results_path(r, "test", r + "/kept/it_900.pt", ""),
            r + "/results_test_checkpoint_it_900.json");
  EXPECT_FALSE(run_results_path(r, "test", r + "_other/checkpoints/last.pt", ""));
  // A search decoding is named, so the greedy results are not overwritten.
  using vln::eval::decoding_tag;
  EXPECT_EQ(decoding_tag("greedy", 10), "");
  EXPECT_EQ(run_results_path(r, "val_unseen", "best", "", decoding_tag("beam", 10)),
            r + "/results_val_unseen_beam10.json");
  EXPECT_EQ(run_results_path(r, "test", "last", "vision", decoding_tag("state_factored", 40)),
            r + "/results_test_last_no_vision_state_factored40.json");
  std::filesystem::remove_all(run);
}
