// vln_study end to end on the tiny world: a small with/without plan (a follower without and with
// the module, a speaker for pragmatic inference, two seeds) run, killed with SIGKILL while it
// trains, resumed to the numbers an uninterrupted study gives, reported, and the report opened
// in headless Chromium.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "../common/tiny_world.hpp"
#include "vln/core/io.hpp"

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

const std::string kBin = VLN_BIN_DIR;

std::string temp_path(const std::string& name) {
  return (fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()))).string();
}

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

struct Outcome {
  int code;
  std::string output;
};

Outcome shell(const std::string& command) {
  const auto out = temp_path("vln_study_cli_out");
  const int status = std::system((command + " > " + out + " 2>&1").c_str());
  Outcome o{WIFEXITED(status) ? WEXITSTATUS(status) : -1, read_text(out)};
  fs::remove(out);
  return o;
}

std::vector<std::string> train_lines(const std::string& log) {
  std::vector<std::string> out;
  std::ifstream in(log);
  for (std::string line; std::getline(in, line);)
    if (line.find("\"type\":\"train\"") != std::string::npos) out.push_back(line);
  return out;
}

// Whether any process still names `text` on its command line (the study's cells after a kill).
bool any_process_names(const std::string& text) {
  for (const auto& entry : fs::directory_iterator("/proc")) {
    const auto name = entry.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::string cmdline = read_text(entry.path().string() + "/cmdline");
    if (cmdline.find(text) != std::string::npos) return true;
  }
  return false;
}

json arm(const std::string& name, const std::string& recipe, int iters) {
  return {{"name", name},
          {"recipe", std::string(VLN_SOURCE_DIR) + "/recipes/" + recipe + ".json"},
          {"set",
           {{"train.iters", iters},
            {"train.val_interval", iters / 2},
            {"model.hidden", 24},
            {"model.word_embedding", 16},
            {"train.batch_size", 8},
            {"tokenizer.min_count", 1},
            {"data.max_val_episodes", 12}}}};
}

class StudyCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    plan_ = temp_path("vln_study_plan") + ".json";
    const json plan = {
        {"name", "tiny_with_without"},
        {"world", vln::test::tiny_world()},
        {"seeds", {1, 2}},
        {"arms",
         {arm("follower", "follower_quick", 80), arm("follower_cum", "follower_causal_quick", 80),
          arm("speaker", "speaker_quick", 10)}},
        {"decodings",
         {{{"name", "greedy"}},
          {{"name", "pragmatic"},
           {"decode", "pragmatic"},
           {"search", "beam"},
           {"beam", 2},
           {"speakers", {{"follower", "speaker"}, {"follower_cum", "speaker"}}}}}},
        {"comparisons", {{{"without", "follower"}, {"with", "follower_cum"}}}}};
    vln::io::write_file_atomic(plan_, plan.dump(2));
  }
  static void TearDownTestSuite() { fs::remove(plan_); }

  static std::string run_command(const std::string& dir) {
    return kBin + "/vln_study run " + plan_ + " --study " + dir + " --jobs 2 --no-progress";
  }

  static std::string plan_;
};
std::string StudyCli::plan_;

TEST_F(StudyCli, KilledMidTrainingItResumesToTheUninterruptedNumbersAndReports) {
  const auto interrupted = temp_path("vln_study_killed"), straight = temp_path("vln_study_once");
  fs::remove_all(interrupted);
  fs::remove_all(straight);
  // Start, wait for the first training to log a few iterations, then SIGKILL the study.
  const auto log = temp_path("vln_study_killed_log");
  const std::string study = kBin + "/vln_study";
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const int out = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(out, STDOUT_FILENO);
    ::dup2(out, STDERR_FILENO);
    ::execl(study.c_str(), study.c_str(), "run", plan_.c_str(), "--study", interrupted.c_str(),
            "--jobs", "2", "--no-progress", static_cast<char*>(nullptr));
    ::_exit(127);
  }
  const auto first = interrupted + "/runs/follower/s1/log.jsonl";
  for (int waited = 0; train_lines(first).size() < 5; ++waited) {
    ASSERT_LT(waited, 3000) << read_text(log);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_EQ(::kill(pid, SIGKILL), 0);
  int status = 0;
  ::waitpid(pid, &status, 0);
  // The cells die with it (SIGTERM: the training checkpoints its last iteration).
  for (int waited = 0; any_process_names(interrupted + "/"); ++waited) {
    ASSERT_LT(waited, 600) << "cells outlived the killed study";
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_LT(train_lines(first).size(), 80u) << "the first training finished before the kill";

  const auto resumed = shell(run_command(interrupted));
  ASSERT_EQ(resumed.code, 0) << resumed.output;
  EXPECT_NE(resumed.output.find("train/follower/s1: resumes"), std::string::npos) << resumed.output;
  const auto once = shell(run_command(straight));
  ASSERT_EQ(once.code, 0) << once.output;
  for (const char* run : {"follower/s1", "follower_cum/s2", "speaker/s1"})
    EXPECT_EQ(train_lines(interrupted + "/runs/" + run + "/log.jsonl"),
              train_lines(straight + "/runs/" + run + "/log.jsonl"))
        << run;
  for (const char* output : {"follower/s1/study/greedy_best_test.json",
                             "follower_cum/s2/study/pragmatic_last_val_unseen.json",
                             "speaker/s2/study/greedy_best_val_seen.json"})
    EXPECT_EQ(vln::io::read_json(interrupted + "/runs/" + output),
              vln::io::read_json(straight + "/runs/" + output))
        << output;

  // Run again: everything is reused, and says why.
  const auto again = shell(run_command(interrupted));
  EXPECT_EQ(again.code, 0);
  EXPECT_NE(again.output.find("16 cells: 16 reused"), std::string::npos) << again.output;

  const auto report = shell(kBin + "/vln_study report " + interrupted + " --resamples 200");
  ASSERT_EQ(report.code, 0) << report.output;
  const auto summary = vln::io::read_json(interrupted + "/report/summary.json");
  const auto& d = summary["numbers"]["greedy, selected checkpoint (val_unseen)"]["val_unseen"]
                         ["follower_cum − follower"]["sr"];
  EXPECT_EQ(d["seeds"], 2);
  EXPECT_TRUE(d.contains("sign_flip_p"));
  EXPECT_LE(d["low"].get<double>(), d["value"].get<double>());
  EXPECT_GE(d["high"].get<double>(), d["value"].get<double>());
  EXPECT_TRUE(summary["pending"].empty());
  const auto html = read_text(interrupted + "/report/index.html");
  EXPECT_NE(html.find("data:image/png;base64,"), std::string::npos);
  EXPECT_EQ(html.find("src=\"http"), std::string::npos);  // nothing from the network
  EXPECT_NE(html.find("<h2 id=\"s1\">greedy, selected checkpoint (val_unseen)</h2>"),
            std::string::npos);
  fs::remove_all(straight);
  fs::remove(log);
}

TEST_F(StudyCli, CommandsListOneCellEachByStage) {
  const auto dir = temp_path("vln_study_commands");
  fs::remove_all(dir);
  const auto stage1 =
      shell(kBin + "/vln_study commands " + plan_ + " --study " + dir + " --stage 1");
  ASSERT_EQ(stage1.code, 0) << stage1.output;
  std::istringstream lines(stage1.output);
  int count = 0;
  for (std::string line; std::getline(lines, line); ++count) {
    EXPECT_EQ(
        line.find(kBin + "/vln_study cell " + dir + "/plan.json --study " + dir + " --cell train/"),
        0u)
        << line;
  }
  EXPECT_EQ(count, 6);  // three arms x two seeds
  // One cell run by hand, as a scheduler would: its decode needs its training first.
  const auto early = shell(kBin + "/vln_study cell " + dir + "/plan.json --study " + dir +
                           " --cell decode/speaker/s1/greedy");
  EXPECT_EQ(early.code, 2);
  EXPECT_NE(early.output.find("needs train/speaker/s1 done first"), std::string::npos)
      << early.output;
  // A plan that changed since is refused, naming both files.
  auto changed = vln::io::read_json(plan_);
  changed["seeds"] = {1};
  const auto other = temp_path("vln_study_plan_changed") + ".json";
  vln::io::write_file_atomic(other, changed.dump());
  const auto refused = shell(kBin + "/vln_study run " + other + " --study " + dir);
  EXPECT_EQ(refused.code, 2);
  EXPECT_NE(refused.output.find("--replan"), std::string::npos) << refused.output;
  fs::remove(other);
  fs::remove_all(dir);
}

// The report of the first test's study in a real browser: it loads, draws every picture, and
// logs nothing to the console.
TEST_F(StudyCli, ReportLoadsInHeadlessChromiumWithoutConsoleErrors) {
  if (shell("command -v chromium").code != 0)
    GTEST_SKIP() << "chromium is not installed (scripts/setup.sh installs it)";
  const auto dir = temp_path("vln_study_killed");
  ASSERT_TRUE(fs::exists(dir + "/report/index.html")) << "runs after the first test";
  const auto shot = dir + "/report/shot.png";
  const auto browser = shell(
      "chromium --headless --no-sandbox --disable-gpu --enable-logging=stderr --v=0 "
      "--window-size=1200,1600 --virtual-time-budget=3000 --screenshot=" +
      shot + " file://" + dir + "/report/index.html");
  EXPECT_EQ(browser.code, 0) << browser.output;
  EXPECT_TRUE(fs::exists(shot)) << browser.output;
  // Console messages and failed loads are logged as CONSOLE / net::ERR lines.
  std::istringstream lines(browser.output);
  for (std::string line; std::getline(lines, line);) {
    EXPECT_EQ(line.find("CONSOLE"), std::string::npos) << line;
    EXPECT_EQ(line.find("net::ERR"), std::string::npos) << line;
    EXPECT_EQ(line.find("Uncaught"), std::string::npos) << line;
  }
  fs::remove_all(dir);
}

}  // namespace
