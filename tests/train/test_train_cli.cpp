// vln_train CLI: usage/data errors exit with code 2 and name the offending key and file; a
// signal checkpoints and exits 143, and --resume finishes the run.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#ifdef VLN_WITH_WORLD
#include "../common/tiny_world.hpp"
#endif

namespace fs = std::filesystem;

namespace {
struct Result {
  int code;
  std::string output;
};
Result run(const std::string& args) {
  auto out = (fs::temp_directory_path() / ("vln_train_cli_" + std::to_string(::getpid()))).string();
  int status =
      std::system((std::string(VLN_TRAIN_BIN) + " " + args + " > " + out + " 2>&1").c_str());
  std::ifstream in(out);
  std::stringstream text;
  text << in.rdbuf();
  fs::remove(out);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, text.str()};
}
std::string write_recipe(const std::string& body) {
  auto path =
      (fs::temp_directory_path() / ("vln_bad_recipe_" + std::to_string(::getpid()) + ".json"))
          .string();
  std::ofstream(path) << body;
  return path;
}
}  // namespace

TEST(TrainCli, UnknownRecipeKeyExits2NamingKeyAndFile) {
  auto path = write_recipe(R"({"train": {"iterations": 10}})");
  auto r = run("--recipe " + path);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("train.iterations"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find(path), std::string::npos) << r.output;
  fs::remove(path);
}

TEST(TrainCli, WrongTypeAndBadSetExit2) {
  auto path = write_recipe(R"({"model": {"hidden": "big"}})");
  auto r = run("--recipe " + path);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("model.hidden"), std::string::npos) << r.output;
  auto ok = write_recipe("{}");
  auto s = run("--recipe " + ok + " --set train.iterz=3");
  EXPECT_EQ(s.code, 2) << s.output;
  EXPECT_NE(s.output.find("train.iterz"), std::string::npos) << s.output;
  auto t = run("--recipe " + ok + " --set train.batch_size=many");
  EXPECT_EQ(t.code, 2) << t.output;
  EXPECT_NE(t.output.find("train.batch_size"), std::string::npos) << t.output;
  auto m = run("--recipe " + ok + " --data /nonexistent/dataset --out /tmp/vln_never");
  EXPECT_EQ(m.code, 2) << m.output;
  EXPECT_NE(m.output.find("/nonexistent/dataset"), std::string::npos) << m.output;
  fs::remove(path);
  fs::remove(ok);
}

TEST(TrainCli, UsageErrorsExit2AndSchemaPrints) {
  EXPECT_EQ(run("--no-such-flag").code, 2);
  EXPECT_EQ(run("").code, 2);
  auto schema = run("--schema");
  EXPECT_EQ(schema.code, 0);
  EXPECT_NE(schema.output.find("`causal.alpha`"), std::string::npos);
}

TEST(TrainCli, NumbersOutOfRangeExit2NamingTheirSource) {
  auto big = write_recipe(R"({"train": {"lr": 1e39}})");
  auto r = run("--recipe " + big);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find(big + ": field 'train.lr'"), std::string::npos) << r.output;
  auto ok = write_recipe("{}");
  auto s = run("--recipe " + ok + " --set train.lr=1e-400");
  EXPECT_EQ(s.code, 2) << s.output;
  EXPECT_NE(s.output.find("--set: train.lr=1e-400: field 'train.lr'"), std::string::npos)
      << s.output;
  EXPECT_EQ(s.output.find(ok), std::string::npos) << s.output;
  fs::remove(ok);
}

namespace {
std::string temp_path(const std::string& name) {
  return (fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()))).string();
}
// Starts `command` through the shell's exec (so the pid is vln_train's), output into `out`.
pid_t spawn(const std::string& command, const std::string& out) {
  pid_t pid = ::fork();
  if (pid == 0) {
    const std::string line = "exec " + command + " > " + out + " 2>&1";
    ::execl("/bin/sh", "sh", "-c", line.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  return pid;
}
std::vector<std::string> lines_of_type(const std::string& log, const std::string& type) {
  std::vector<std::string> out;
  std::ifstream in(log);
  for (std::string line; std::getline(in, line);)
    if (line.find("\"type\":\"" + type + "\"") != std::string::npos) out.push_back(line);
  return out;
}
std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}
}  // namespace

#ifdef VLN_WITH_WORLD
// SIGTERM during training: a second trainer on the same run dir is refused while it runs; the
// signal checkpoints the last finished iteration and exits 143; --resume then ends where an
// uninterrupted run ends, log line for log line.
TEST(TrainCli, SigtermCheckpointsAndResumeFinishesLikeAnUninterruptedRun) {
  const std::string& world = vln::test::tiny_world();
  auto recipe = write_recipe("{}");
  const std::string common =
      "--recipe " + recipe + " --data " + world +
      " --no-progress --set data.features=synthetic --set model.word_embedding=16"
      " --set model.action_embedding=8 --set model.hidden=24 --set train.batch_size=8"
      " --set train.val_interval=50 --set tokenizer.min_count=1 --set train.lr=0.003"
      " --set 'data.val_splits=[\"val_seen\"]' --set data.max_val_episodes=4";
  const auto interrupted = temp_path("vln_train_cli_sigterm"),
             straight = temp_path("vln_train_cli_straight");
  fs::remove_all(interrupted);
  fs::remove_all(straight);
  const auto out = temp_path("vln_train_cli_sigterm_out");
  pid_t pid = spawn(
      std::string(VLN_TRAIN_BIN) + " " + common + " --set train.iters=1000000 --out " + interrupted,
      out);
  ASSERT_GT(pid, 0);
  for (int waited = 0; lines_of_type(interrupted + "/log.jsonl", "train").size() < 3; ++waited) {
    ASSERT_LT(waited, 3000) << "no training progress: " << read_text(out);
    ::usleep(20000);
  }
  auto second = run(common + " --set train.iters=1000000 --out " + interrupted);
  EXPECT_EQ(second.code, 2) << second.output;
  EXPECT_NE(second.output.find("run dir is in use by pid " + std::to_string(pid)),
            std::string::npos)
      << second.output;

  ASSERT_EQ(::kill(pid, SIGTERM), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  const std::string output = read_text(out);
  ASSERT_TRUE(WIFEXITED(status)) << output;
  EXPECT_EQ(WEXITSTATUS(status), 143) << output;
  const std::string said = "stopped by SIGTERM after iteration ";
  auto at = output.find(said);
  ASSERT_NE(at, std::string::npos) << output;
  const long stopped = std::stol(output.substr(at + said.size()));
  EXPECT_GE(stopped, 3);
  std::cout << "SIGTERM stopped the run after iteration " << stopped << "\n";
  EXPECT_TRUE(fs::exists(interrupted + "/checkpoints/last.pt"));
  EXPECT_EQ(lines_of_type(interrupted + "/log.jsonl", "train").size(),
            static_cast<std::size_t>(stopped));

  const std::string iters = " --set train.iters=" + std::to_string(stopped + 10);
  auto resumed = run(common + iters + " --allow-change train.iters --resume --out " + interrupted);
  EXPECT_EQ(resumed.code, 0) << resumed.output;
  EXPECT_NE(resumed.output.find("at iteration " + std::to_string(stopped)), std::string::npos)
      << resumed.output;
  auto reference = run(common + iters + " --out " + straight);
  EXPECT_EQ(reference.code, 0) << reference.output;
  const auto a = lines_of_type(interrupted + "/log.jsonl", "train");
  const auto b = lines_of_type(straight + "/log.jsonl", "train");
  EXPECT_EQ(a.size(), static_cast<std::size_t>(stopped + 10));
  EXPECT_EQ(a, b);
  EXPECT_EQ(lines_of_type(interrupted + "/log.jsonl", "val"),
            lines_of_type(straight + "/log.jsonl", "val"));
  fs::remove(out);
  fs::remove(recipe);
  fs::remove_all(interrupted);
  fs::remove_all(straight);
}
#endif  // VLN_WITH_WORLD
