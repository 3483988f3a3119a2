#include "vln/core/revision.hpp"

#include <cstdio>

namespace vln {
namespace {

std::string first_line_of(const std::string& command) {
  std::string out;
  if (FILE* pipe = popen(command.c_str(), "r")) {
    char buf[256];
    while (std::fgets(buf, sizeof buf, pipe)) out += buf;
    if (pclose(pipe) != 0) out.clear();
  }
  while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
  return out;
}

}  // namespace

std::string source_revision() {
#ifdef VLN_CORE_SOURCE_DIR
  std::string rev = first_line_of("git -C '" VLN_CORE_SOURCE_DIR "' rev-parse HEAD 2>/dev/null");
#else
  std::string rev = first_line_of("git rev-parse HEAD 2>/dev/null");
#endif
  return rev.empty() ? "unknown" : rev;
}

}  // namespace vln
