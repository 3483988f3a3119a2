// vln_eval end to end: outputs and exit codes for good and bad inputs.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace {

const std::string kBin = VLN_EVAL_BIN;
const std::string kFullBin = VLN_EVAL_FULL_BIN;
const std::string kWorld = std::string(VLN_SOURCE_DIR) + "/tests/fixtures/eval/world";
const std::string kHand = std::string(VLN_SOURCE_DIR) + "/tests/fixtures/eval/results_hand.json";

struct RunResult {
  int code;
  std::string output;
};

RunResult run_command(const std::string& cmd) {
  FILE* pipe = ::popen(cmd.c_str(), "r");
  std::string out;
  char buf[4096];
  while (std::size_t n = std::fread(buf, 1, sizeof(buf), pipe)) out.append(buf, n);
  int status = ::pclose(pipe);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

RunResult run(const std::string& args) {
  return run_command(kBin + " " + args + " 2>&1");
}

std::string temp_file(const std::string& name, const std::string& text) {
  auto path = std::filesystem::temp_directory_path() /
              ("vln_eval_cli_" + std::to_string(::getpid()) + "_" + name);
  std::ofstream(path) << text;
  return path.string();
}

const std::string kArgs = " --split val_seen --data " + kWorld;

TEST(EvalCli, ScoresResultsAsTableAndJson) {
  RunResult r = run("--results " + kHand + kArgs);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("3 episodes"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("NE        3.3333"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("SPL       0.5000"), std::string::npos) << r.output;
  r = run("--results " + kHand + kArgs + " --json");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("\"nav_error\": 3.3333333333333335"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("\"per_episode\""), std::string::npos);
}

TEST(EvalCli, AgentsWriteAndScore) {
  std::string out = temp_file("shortest.json", "");
  RunResult r = run("--agent shortest --out " + out + kArgs);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("SR        1.0000"), std::string::npos) << r.output;
  r = run("--results " + out + kArgs);
  EXPECT_EQ(r.code, 0) << r.output;
  r = run("--agent random --seed 3" + kArgs);
  EXPECT_EQ(r.code, 0) << r.output;
  r = run("--agent stop" + kArgs + " --json");
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("\"success_rate\": 0.0"), std::string::npos) << r.output;
  std::filesystem::remove(out);
}

// EnvDrop's candidate teacher through the panoramic executor on the fixture world: 2_0 (E B C,
// heading 180 deg) turns right 9 times at B before moving to C (the executor always turns
// right), 3_0 (C D F, heading 0) turns right 3 times at C; STOP adds no entry.
TEST(EvalCli, PanoramicTeacherRecordsTheExecutorsEntries) {
  std::string out = temp_file("panoramic.json", "");
  RunResult r = run("--agent teacher --action-space panoramic --out " + out + kArgs);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("teacher (panoramic) agent"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("SR        1.0000"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("SPL       1.0000"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("steps     6.3333"), std::string::npos) << r.output;  // (3 + 11 + 5) / 3
  std::ifstream in(out);
  const std::string text{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  const std::string e2 = R"(["vpE", 3.141592653589793, 0.0], ["vpB", 3.141592653589793, 0.0], )"
                         R"(["vpB", 3.665191429188092, 0.0])";
  EXPECT_NE(text.find(e2), std::string::npos) << text;
  EXPECT_NE(text.find(R"(["vpB", 1.5707963267948966, 0.0], ["vpC", 1.5707963267948966, 0.0]]})"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find(R"(["vpC", 0.0, 0.0], ["vpC", 0.5235987755982988, 0.0])"), std::string::npos)
      << text;
  // The default stays the low-level teacher.
  const RunResult low = run("--agent teacher" + kArgs);
  ASSERT_EQ(low.code, 0) << low.output;
  EXPECT_EQ(low.output, run("--agent teacher --action-space low-level" + kArgs).output);
  EXPECT_EQ(low.output.find("panoramic"), std::string::npos) << low.output;
  r = run("--agent shortest --action-space panoramic" + kArgs);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("applies to --agent teacher only"), std::string::npos) << r.output;
  EXPECT_EQ(run("--agent teacher --action-space sideways" + kArgs).code, 2);
  std::filesystem::remove(out);
}

// Real val_seen and val_unseen: the panoramic teacher succeeds everywhere, along shortest paths,
// with EnvDrop's trajectory granularity (~25 entries per episode, digest 2.5).
TEST(EvalCliR2R, PanoramicTeacherSucceedsOnValSeenAndUnseen) {
  const std::string data = VLN_SHARED_DATA;
  if (!std::filesystem::exists(data + "/connectivity/scans.txt"))
    GTEST_SKIP() << "real data not found at " << data << " (../shared/data); r2r tests skipped";
  for (const std::string split : {"val_seen", "val_unseen"}) {
    RunResult r = run("--agent teacher --action-space panoramic --json --split " + split +
                      " --data " + data + "/r2r --connectivity " + data + "/connectivity");
    ASSERT_EQ(r.code, 0) << r.output.substr(0, 2000);
    const auto report = nlohmann::json::parse(r.output.substr(r.output.find('{')));
    const auto& summary = report.at("summary");
    EXPECT_EQ(report.at("episodes"), split == "val_seen" ? 1020 : 2349);
    EXPECT_EQ(summary.at("success_rate").get<double>(), 1.0) << split;
    EXPECT_EQ(summary.at("nav_error").get<double>(), 0.0) << split;
    EXPECT_GT(summary.at("spl").get<double>(), 0.9999) << split;
    EXPECT_GT(summary.at("steps").get<double>(), 20.0) << split;
    EXPECT_LT(summary.at("steps").get<double>(), 32.0) << split;
  }
}

TEST(EvalCli, DrawsTheFirstEpisodesAsPictures) {
  const auto dir =
      std::filesystem::temp_directory_path() / ("vln_eval_cli_draw_" + std::to_string(::getpid()));
  RunResult r = run("--results " + kHand + kArgs + " --draw " + dir.string() + " --draw-count 2");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("drew 2 episodes"), std::string::npos) << r.output;
  std::vector<std::string> names;
  for (const auto& entry : std::filesystem::directory_iterator(dir))
    names.push_back(entry.path().filename().string());
  std::sort(names.begin(), names.end());
  // The first two episodes of the split, named by instr_id; each a PNG.
  ASSERT_EQ(names, (std::vector<std::string>{"1_0.png", "2_0.png"}));
  for (const auto& name : names) {
    std::ifstream in(dir / name, std::ios::binary);
    char magic[4] = {};
    in.read(magic, 4);
    EXPECT_EQ(std::string(magic + 1, 3), "PNG") << name;
  }
  r = run("--results " + kHand + kArgs + " --draw " + dir.string() + " --draw-count 0");
  EXPECT_EQ(r.code, 2) << r.output;
  std::filesystem::remove_all(dir);
}

TEST(EvalCli, BadInputsExitWithCode2AndSayWhy) {
  struct Case {
    std::string name, results, expect;
  };
  const std::string ok1 = R"({"instr_id": "1_0", "trajectory": [["vpA", 0, 0]]})";
  const std::string ok2 = R"({"instr_id": "2_0", "trajectory": [["vpE", 0, 0]]})";
  const Case cases[] = {
      {"malformed", "[{\"instr_id\": \n", "line 2 column 1: malformed JSON"},
      {"notlist", "{}", "expected a list"},
      {"nofield", "[{\"instr_id\": \"1_0\"}]", "field 'trajectory': missing"},
      {"wrongtype", "[{\"instr_id\": \"1_0\", \"trajectory\": [[1, 0, 0]]}]", "trajectory[0][0]"},
      {"missing", "[" + ok1 + "]", "missing 2 of 3 instruction ids"},
      {"start", "[" + ok1 + "," + ok2 + R"(, {"instr_id": "3_0", "trajectory": [["vpA", 0, 0]]}])",
       "expected the episode's start viewpoint vpC"},
      {"unknown",
       "[" + ok1 + "," + ok2 +
           R"(, {"instr_id": "3_0", "trajectory": [["vpC", 0, 0], ["vpQ", 0, 0]]}])",
       "unknown viewpoint vpQ"},
      {"jump",
       "[" + ok1 + "," + ok2 +
           R"(, {"instr_id": "3_0", "trajectory": [["vpC", 0, 0], ["vpF", 0, 0]]}])",
       "not adjacent"},
  };
  for (const auto& c : cases) {
    std::string file = temp_file(c.name + ".json", c.results);
    RunResult r = run("--results " + file + kArgs);
    EXPECT_EQ(r.code, 2) << c.name << ": " << r.output;
    EXPECT_NE(r.output.find("vln_eval: error: "), std::string::npos) << c.name << ": " << r.output;
    EXPECT_NE(r.output.find(c.expect), std::string::npos) << c.name << ": " << r.output;
    std::filesystem::remove(file);
  }
  std::string jump =
      temp_file("jump_ok.json",
                "[" + ok1 + "," + ok2 +
                    R"(, {"instr_id": "3_0", "trajectory": [["vpC", 0, 0], ["vpF", 0, 0]]}])");
  EXPECT_EQ(run("--results " + jump + kArgs + " --allow-jumps").code, 0);
  std::filesystem::remove(jump);
}

// val_unseen of the fixture world: path 5 has a fourth instruction (5_3), as val_seen path 757.
TEST(EvalCli, OfficialInstructionRuleByDefaultAllOnRequest) {
  const std::string unseen = " --split val_unseen --data " + kWorld;
  const std::string all = temp_file("all_instructions.json", "");
  ASSERT_EQ(run("--agent shortest --all-instructions --out " + all + unseen).code, 0);
  const std::string defaults = temp_file("shortest_default.json", "");
  RunResult r = run("--agent shortest --out " + defaults + unseen);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("6 episodes (instructions <path_id>_0..2 of each path, as the official "
                          "eval.py; 1 other instruction(s) not scored)"),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("ignoring 1 other instruction(s) (5_3;"), std::string::npos) << r.output;

  // A file without 5_3 (as the official script accepts it): scored by default ...
  std::string text;
  {
    std::ifstream in(all);
    text.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  const auto cut = text.find(", {\"instr_id\": \"5_3\"");
  ASSERT_NE(cut, std::string::npos) << text;
  const std::string without = temp_file("without_5_3.json", text.substr(0, cut) + "]");
  r = run("--results " + without + unseen + " --json");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("\"episodes\": 6"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("\"instructions\": \"official\""), std::string::npos) << r.output;
  // ... and refused with --all-instructions, which scores all 7.
  r = run("--results " + without + unseen + " --all-instructions");
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("missing 1 of 7 instruction ids"), std::string::npos) << r.output;
  r = run("--results " + all + unseen + " --all-instructions --json");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("\"episodes\": 7"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("\"instructions\": \"all\""), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("ignoring"), std::string::npos) << r.output;
  for (const auto& f : {all, defaults, without}) std::filesystem::remove(f);
}

// Scoring must not pay for loading LibTorch (0.45 s) or OpenCV's codecs: ldd lists every
// shared library the loader maps, dependencies of dependencies included.
TEST(EvalCli, ScoringBinaryLoadsNeitherLibTorchNorOpenCV) {
  const RunResult light = run_command("ldd " + kBin);
  ASSERT_EQ(light.code, 0) << light.output;
  ASSERT_NE(light.output.find("libc.so"), std::string::npos) << light.output;
  EXPECT_EQ(light.output.find("torch"), std::string::npos) << light.output;
  EXPECT_EQ(light.output.find("opencv"), std::string::npos) << light.output;
  const RunResult full = run_command("ldd " + kFullBin);
  ASSERT_EQ(full.code, 0) << full.output;
  EXPECT_NE(full.output.find("opencv"), std::string::npos) << full.output;
#ifdef VLN_EVAL_FULL_HAS_TORCH
  EXPECT_NE(full.output.find("libtorch"), std::string::npos) << full.output;
#endif
}

// --run and --draw are carried out by vln_eval_full, which vln_eval starts from its own
// directory with the same arguments; --help documents both.
TEST(EvalCli, RunAndDrawGoOnToTheFullBinary) {
  RunResult r = run("--help");
  ASSERT_EQ(r.code, 0);
  for (const char* text :
       {"--run", "--checkpoint", "--ablate", "--decode", "--beam", "--draw", "vln_eval_full"})
    EXPECT_NE(r.output.find(text), std::string::npos) << text;
  EXPECT_EQ(run_command(kFullBin + " --help").output, r.output);
  r = run("--run /nonexistent/run" + kArgs);
  EXPECT_EQ(r.code, 2) << r.output;
#ifdef VLN_EVAL_FULL_HAS_TORCH
  EXPECT_NE(r.output.find("/nonexistent/run: field '--run': not a training run"), std::string::npos)
      << r.output;
#else
  EXPECT_NE(r.output.find("no LibTorch"), std::string::npos) << r.output;
#endif
  // Without its sibling, vln_eval still scores and says why --draw cannot run.
  const auto alone =
      std::filesystem::temp_directory_path() / ("vln_eval_alone_" + std::to_string(::getpid()));
  std::filesystem::create_directories(alone);
  std::filesystem::copy_file(kBin, alone / "vln_eval");
  const std::string lone = (alone / "vln_eval").string();
  r = run_command(lone + " --results " + kHand + kArgs + " 2>&1");
  EXPECT_EQ(r.code, 0) << r.output;
  r = run_command(lone + " --results " + kHand + kArgs + " --draw " + alone.string() + " 2>&1");
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("cannot start vln_eval_full"), std::string::npos) << r.output;
  std::filesystem::remove_all(alone);
}

// A split whose path starts at an excluded viewpoint: exit 2 blaming the split file (record,
// field, and the connectivity file that excludes it), not the results file.
TEST(EvalCli, ExcludedStartBlamesTheSplitFile) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("vln_eval_cli_excluded_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string split = (dir / "R2R_val_seen.json").string();
  std::ofstream(split)
      << R"([{"distance": 2.0, "scan": "line", "path_id": 8, "path": ["vpX", "vpA"],
                               "heading": 0.0, "instructions": ["Step out of the closet."]}])";
  const std::string results =
      temp_file("excluded_start.json", R"([{"instr_id": "8_0", "trajectory": [["vpX", 0, 0]]}])");
  RunResult r = run("--results " + results + " --split val_seen --data " + dir.string() +
                    " --connectivity " + kWorld + "/connectivity");
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("vln_eval: error: " + split +
                          ": instr_id 8_0: field 'path[0]': viewpoint vpX is excluded"),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find(kWorld + "/connectivity/line_connectivity.json"), std::string::npos)
      << r.output;
  EXPECT_EQ(r.output.find(results), std::string::npos) << r.output;
  std::filesystem::remove_all(dir);
  std::filesystem::remove(results);
}

// A split entry whose scan has no graph is the split file's fault, whichever agent scores it.
TEST(EvalCli, UnknownScanInTheSplitBlamesTheSplitFile) {
  const auto dir =
      std::filesystem::temp_directory_path() / ("vln_eval_cli_scan_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string split = (dir / "R2R_val_seen.json").string();
  std::ofstream(split) << R"([{"distance": 2.0, "scan": "nowhere", "path_id": 8,
                               "path": ["vpA", "vpB"], "heading": 0.0,
                               "instructions": ["Walk on."]}])";
  for (const std::string agent : {"shortest", "random", "teacher"}) {
    RunResult r = run("--agent " + agent + " --split val_seen --data " + dir.string() +
                      " --connectivity " + kWorld + "/connectivity");
    EXPECT_EQ(r.code, 2) << agent << ": " << r.output;
    EXPECT_NE(r.output.find(split + ": entry 0 (path_id 8): field 'scan'"), std::string::npos)
        << agent << ": " << r.output;
  }
  std::filesystem::remove_all(dir);
}

// CLI11 alone would wrap -1 to 2^64-1 and saturate 2^64: the random agent's seed is strict.
TEST(EvalCli, SeedOutOfRangeExitsWithCode2) {
  for (const std::string seed : {"-1", "18446744073709551616", "1.5", "x"}) {
    RunResult r = run("--agent random --seed " + seed + kArgs);
    EXPECT_EQ(r.code, 2) << seed << ": " << r.output;
    EXPECT_NE(r.output.find("--seed: field 'seed': expected a decimal integer"), std::string::npos)
        << r.output;
  }
  EXPECT_EQ(run("--agent random --seed 18446744073709551615" + kArgs).code, 0);
}

// --instructions: a speaker's generated instructions scored with BLEU (tests/eval/test_bleu.cpp
// checks the values). Fixture val_unseen: path 4 has 3 instructions, path 5 has 4.
TEST(EvalCli, ScoresGeneratedInstructionsWithBleu) {
  const std::string unseen = " --split val_unseen --data " + kWorld;
  // 4: its first instruction verbatim; 5: its fourth, which is no reference (only 5_0..2 are).
  std::string gen = temp_file(
      "generated.json", R"({"4_1": {"words": ["go", "right", "and", "turn", "left", "into", )"
                        R"("the", "alcove", "."]}, "5_0": {"words": ["a", "fourth", )"
                        R"("instruction", ",", "as", "val_seen", "path", "757", "has", "."]}})");
  RunResult r = run("--instructions " + gen + unseen + " --json");
  ASSERT_EQ(r.code, 0) << r.output;
  const auto j = nlohmann::json::parse(r.output);
  EXPECT_EQ(j["paths_scored"], 2);
  EXPECT_EQ(j["paths_skipped"], 0);
  EXPECT_GT(j["bleu"].get<double>(), 10.0);  // x100: path 4 matches, path 5 hardly
  EXPECT_LT(j["bleu"].get<double>(), 90.0);
  EXPECT_GE(j["unpenalized_bleu"].get<double>(), j["bleu"].get<double>());
  r = run("--instructions " + gen + unseen);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("2 paths scored, 0 skipped"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("unpenalized_bleu"), std::string::npos) << r.output;
  // val_seen paths have one instruction each: all skipped, but each still needs a hypothesis.
  std::string seen_gen =
      temp_file("generated_seen.json", R"({"1_0": {"words": ["walk"]}, "2_0": {"words": ["go"]}})");
  r = run("--instructions " + seen_gen + kArgs);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("path_id 3"), std::string::npos) << r.output;
  std::string all_seen = temp_file(
      "generated_seen_all.json",
      R"({"1_0": {"words": ["walk"]}, "2_0": {"words": ["go"]}, "3_0": {"words": ["on"]}})");
  r = run("--instructions " + all_seen + kArgs);
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("0 paths scored, 3 skipped"), std::string::npos) << r.output;
  // Bad files and option clashes exit with 2 and say why.
  r = run("--instructions " + gen + kArgs);  // path 4 is not in val_seen
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("instr_id 4_1"), std::string::npos) << r.output;
  std::string bad = temp_file("generated_bad.json", R"({"4_0": {"words": ["go", 1]}})");
  r = run("--instructions " + bad + unseen);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("words[1]"), std::string::npos) << r.output;
  for (const std::string& clash : {" --results " + kHand, std::string(" --agent stop"),
                                   std::string(" --run runs/x"), std::string(" --out x.json")}) {
    r = run("--instructions " + gen + unseen + clash);
    EXPECT_EQ(r.code, 2) << clash;
    EXPECT_NE(r.output.find("excludes"), std::string::npos) << r.output;
  }
  for (const std::string& file : {gen, seen_gen, all_seen, bad}) std::filesystem::remove(file);
}

TEST(EvalCli, UsageErrors) {
  EXPECT_EQ(run("--help").code, 0);
  EXPECT_EQ(run(kArgs).code, 2);                  // neither --results nor --agent
  EXPECT_EQ(run("--agent fly" + kArgs).code, 2);  // not a known agent
  EXPECT_EQ(run("--results /nonexistent.json" + kArgs).code, 2);
  EXPECT_EQ(run("--results " + kHand + " --agent stop" + kArgs).code, 2);
  RunResult r = run("--agent stop --split train --data " + kWorld);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("split 'train' not found"), std::string::npos) << r.output;
  r = run("--agent stop --split val_seen --data /nonexistent/dir");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("dataset directory does not exist"), std::string::npos) << r.output;
  // --decode: a known decoding, with --run only; --beam with a search only.
  r = run("--run " + kWorld + " --decode sideways" + kArgs);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("--decode"), std::string::npos) << r.output;
  EXPECT_EQ(run("--agent stop --decode beam" + kArgs).code, 2);
  EXPECT_EQ(run("--run " + kWorld + " --beam 4" + kArgs).code, 2);
  EXPECT_EQ(run("--run " + kWorld + " --decode beam --beam 0" + kArgs).code, 2);
}

}  // namespace
