// Levelled logging with a replaceable sink (default: stderr). Thread-safe.
#pragma once

#include <functional>
#include <sstream>
#include <string>

namespace vln::log {

enum class Level { Debug = 0, Info = 1, Warn = 2, Error = 3, Off = 4 };

using Sink = std::function<void(Level, const std::string&)>;

void set_level(Level level);
Level level();
/// Replace the sink (e.g. to capture logs in tests). Passing nullptr restores stderr.
void set_sink(Sink sink);
void write(Level level, const std::string& message);
/// Parse "debug|info|warn|error|off"; throws vln::DataError naming `source` otherwise.
Level parse_level(const std::string& text, const std::string& source);

}  // namespace vln::log

#define VLN_LOG(LEVEL, msg)                                          \
  do {                                                               \
    if (::vln::log::Level::LEVEL >= ::vln::log::level()) {           \
      std::ostringstream vln_log_os_;                                \
      vln_log_os_ << msg;                                            \
      ::vln::log::write(::vln::log::Level::LEVEL, vln_log_os_.str()); \
    }                                                                \
  } while (0)
#define VLN_DEBUG(msg) VLN_LOG(Debug, msg)
#define VLN_INFO(msg) VLN_LOG(Info, msg)
#define VLN_WARN(msg) VLN_LOG(Warn, msg)
#define VLN_ERROR(msg) VLN_LOG(Error, msg)
