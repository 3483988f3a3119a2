// bin/vln_world end to end: argument validation and what `build` does to an existing directory.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "vln/core/io.hpp"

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

}  // namespace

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
