// The tiny synthetic world the agent, trainer and tool tests train on: one per test process,
// built on first use into a temp dir and removed when the process exits.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <string>
#include <system_error>

#include "vln/core/log.hpp"
#include "vln/world/builder.hpp"

namespace vln::test {

/// Builds the `tiny` preset (seed 1, one thread, no preview pictures, warnings only) into
/// <temp>/<name>_<pid> and returns that directory; the caller removes it.
inline std::string build_tiny_world(const std::string& name) {
  const auto dir =
      std::filesystem::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
  auto config = world::preset_config("tiny", 1);
  config.progress = false;
  config.threads = 1;
  config.preview_panoramas = 0;
  log::set_level(log::Level::Warn);
  world::build_world(config, dir.string());
  return dir.string();
}

/// This process's tiny world (build_tiny_world on the first call), removed at exit. Tests must
/// not write into it.
inline const std::string& tiny_world() {
  struct BuiltWorld {
    std::string dir;
    ~BuiltWorld() {
      std::error_code ignored;
      std::filesystem::remove_all(dir, ignored);
    }
  };
  static const BuiltWorld world{build_tiny_world("vln_tiny_world")};
  return world.dir;
}

}  // namespace vln::test
