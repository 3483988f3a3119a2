#include "vln/core/log.hpp"

#include <atomic>
#include <iostream>
#include <mutex>

#include "vln/core/error.hpp"

namespace vln::log {
namespace {
std::atomic<Level> g_level{Level::Info};
std::mutex g_mutex;
Sink g_sink;

const char* level_name(Level level) {
  switch (level) {
    case Level::Debug: return "debug";
    case Level::Info: return "info";
    case Level::Warn: return "warn";
    case Level::Error: return "error";
    case Level::Off: return "off";
  }
  return "?";
}
}  // namespace

void set_level(Level level) { g_level = level; }
Level level() { return g_level; }

void set_sink(Sink sink) {
  std::lock_guard<std::mutex> lock(g_mutex);
  g_sink = std::move(sink);
}

void write(Level level, const std::string& message) {
  std::lock_guard<std::mutex> lock(g_mutex);
  if (g_sink) {
    g_sink(level, message);
    return;
  }
  std::cerr << "[vln " << level_name(level) << "] " << message << '\n';
}

Level parse_level(const std::string& text, const std::string& source) {
  for (Level l : {Level::Debug, Level::Info, Level::Warn, Level::Error, Level::Off})
    if (text == level_name(l)) return l;
  throw DataError(source, "", "log-level",
                  "expected one of debug, info, warn, error, off; got '" + text + "'");
}

}  // namespace vln::log
