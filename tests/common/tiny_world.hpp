// The tiny synthetic world the agent and trainer tests train on, built into a temp dir.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <string>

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

}  // namespace vln::test
