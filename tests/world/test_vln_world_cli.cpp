// bin/vln_world end to end: argument validation and what `build` does to an existing directory.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "vln/core/io.hpp"
#include "vln/world/builder.hpp"

namespace fs = std::filesystem;

namespace {

const std::string& temp_root() {
  static const std::string root = [] {
    std::string dir =
        (fs::temp_directory_path() / ("vln_world_cli_" + std::to_string(::getpid()))).string();
    fs::remove_all(dir);
    fs::create_directories(dir);
    return dir;
  }();
  return root;
}

struct Outcome {
  int code;
  std::string err;
};

Outcome run_tool(const std::string& args) {
  const std::string err = temp_root() + "/stderr.txt";
  const std::string cmd = std::string(VLN_WORLD_TOOL) + " " + args + " >/dev/null 2>" + err;
  const int status = std::system(cmd.c_str());
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, vln::io::read_file(err)};
}

std::string help_of(const std::string& args) {
  const std::string out = temp_root() + "/help.txt";
  const std::string cmd = std::string(VLN_WORLD_TOOL) + " " + args + " --help >" + out + " 2>&1";
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
  return vln::io::read_file(out);
}

}  // namespace

// Every preset the builder knows is named in `build --help` (the help once lagged two behind).
TEST(VlnWorldCli, HelpNamesEveryPreset) {
  const std::string help = help_of("build");
  for (const std::string& preset : vln::world::preset_names())
    EXPECT_NE(help.find(preset + " ("), std::string::npos) << preset << " missing from:\n" << help;
}

TEST(VlnWorldCli, SeedOutsideUint64IsRefusedWithExit2) {
  const std::string out = " --no-progress --out " + temp_root() + "/never";
  // CLI11 alone wrapped -1 to 2^64-1 and saturated 2^64 to it; octal/hex forms were accepted too.
  for (const char* seed : {"-1", "18446744073709551616", "1e3", "0x10", "", "+5"}) {
    Outcome o = run_tool(std::string("build --preset tiny --seed '") + seed + "'" + out);
    EXPECT_EQ(o.code, 2) << "seed '" << seed << "': " << o.err;
    EXPECT_NE(o.err.find("--seed"), std::string::npos) << o.err;
    EXPECT_FALSE(fs::exists(temp_root() + "/never")) << seed;
  }
  Outcome o = run_tool("build --preset tiny --seed -1" + out);
  EXPECT_EQ(o.code, 2) << o.err;
  EXPECT_NE(o.err.find("expected a decimal integer 0..18446744073709551615, got '-1'"),
            std::string::npos)
      << o.err;
}

namespace {
std::set<std::string> scans_of(const std::string& dir) {
  std::set<std::string> out;
  std::istringstream in(vln::io::read_file(dir + "/scans.txt"));
  for (std::string line; std::getline(in, line);) out.insert(line);
  return out;
}
}  // namespace

TEST(VlnWorldCli, NonEmptyOutNeedsForceWhichClearsAnEarlierWorld) {
  const std::string dir = temp_root() + "/world";
  const std::string build = "build --preset tiny --no-progress --threads 2 --out " + dir;
  fs::create_directories(dir);  // empty: fine without --force
  ASSERT_EQ(run_tool(build + " --seed 3").code, 0);
  const std::set<std::string> old_scans = scans_of(dir);
  const std::string old_train = vln::io::read_file(dir + "/R2R_train.json");

  Outcome o = run_tool(build + " --seed 4");
  EXPECT_EQ(o.code, 2);
  EXPECT_NE(o.err.find(dir + ": field '--out': directory is not empty; use --force"),
            std::string::npos)
      << o.err;
  EXPECT_EQ(vln::io::read_file(dir + "/R2R_train.json"), old_train);  // untouched

  ASSERT_EQ(run_tool(build + " --seed 4 --force").code, 0);
  const std::set<std::string> new_scans = scans_of(dir);
  EXPECT_NE(new_scans, old_scans);
  // Nothing of the old world is left: every connectivity file and scene is a new scan's.
  for (const auto& e : fs::directory_iterator(dir + "/connectivity")) {
    const std::string name = e.path().filename().string();
    if (name == "scans.txt") continue;
    EXPECT_TRUE(new_scans.count(name.substr(0, name.find('_')))) << name << " left behind";
  }
  for (const auto& e : fs::directory_iterator(dir + "/scenes"))
    EXPECT_TRUE(new_scans.count(e.path().filename().string())) << e.path() << " left behind";
  // A build stopped before world.json (written last) can still be cleared.
  fs::remove(dir + "/world.json");
  EXPECT_EQ(run_tool(build + " --seed 5 --force").code, 0);
  EXPECT_TRUE(fs::exists(dir + "/world.json"));
}

TEST(VlnWorldCli, ForceRefusesToClearWhatIsNotAVlnWorld) {
  struct Case {
    std::vector<std::pair<std::string, std::string>> files;
    std::string why;
  };
  const std::vector<Case> cases = {
      {{{"notes.txt", "mine"}}, "it has neither world.json nor scans.txt"},
      {{{"scans.txt", "a\n"}, {"thesis.pdf", "x"}}, "'thesis.pdf' is not part of a vln dataset"},
      {{{"world.json", "{\"generator\": \"someone\"}"}}, "was not written by vln_world"},
  };
  int k = 0;
  for (const Case& c : cases) {
    const std::string dir = temp_root() + "/foreign" + std::to_string(k++);
    fs::create_directories(dir);
    for (const auto& [name, text] : c.files) std::ofstream(dir + "/" + name) << text;
    Outcome o = run_tool("build --preset tiny --no-progress --force --out " + dir);
    EXPECT_EQ(o.code, 2) << o.err;
    EXPECT_NE(o.err.find(dir + ": field '--force': refusing to clear it: "), std::string::npos)
        << o.err;
    EXPECT_NE(o.err.find(c.why), std::string::npos) << o.err;
    for (const auto& [name, text] : c.files)
      EXPECT_EQ(vln::io::read_file(dir + "/" + name), text) << name;
    EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()),
              static_cast<std::ptrdiff_t>(c.files.size()));
  }
}
