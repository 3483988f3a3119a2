// vln_train CLI: usage/data errors exit with code 2 and name the offending key and file.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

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
