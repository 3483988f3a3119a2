// What every fuzz target shares: the input as text or as a scratch file, and the one rule a
// parser must keep on any input - it returns, or it throws vln::DataError. Any other exception
// escapes LLVMFuzzerTestOneInput, std::terminate aborts, and libFuzzer reports the input.
#pragma once

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "vln/core/error.hpp"

namespace vln::fuzz {

inline std::string as_text(const std::uint8_t* data, std::size_t size) {
  return std::string(reinterpret_cast<const char*>(data), size);
}

/// A file that holds the input, for parsers that read a path: one per process (libFuzzer runs
/// inputs one after another), removed at exit. In $VLN_FUZZ_SCRATCH (a directory of the target's
/// own; fuzz/run.sh sets it) its path is the same on every run, so that a fixed seed explores the
/// same inputs (the parsers' work on a path of another length is other code); else under $TMPDIR
/// with the process id in its name.
class ScratchFile {
 public:
  explicit ScratchFile(const std::string& name) {
    if (const char* dir = std::getenv("VLN_FUZZ_SCRATCH"); dir && *dir) {
      path_ = std::string(dir) + "/" + name;
      return;
    }
    const char* tmp = std::getenv("TMPDIR");
    path_ = std::string(tmp && *tmp ? tmp : "/tmp") + "/vln_fuzz_" + std::to_string(::getpid()) +
            "_" + name;
  }
  ~ScratchFile() { std::remove(path_.c_str()); }
  ScratchFile(const ScratchFile&) = delete;
  ScratchFile& operator=(const ScratchFile&) = delete;

  /// Writes the bytes and returns the path.
  const std::string& write(const std::string& bytes) const {
    std::FILE* f = std::fopen(path_.c_str(), "wb");
    if (!f) std::abort();
    if (!bytes.empty() && std::fwrite(bytes.data(), 1, bytes.size(), f) != bytes.size())
      std::abort();
    std::fclose(f);
    return path_;
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

/// Runs one parse; DataError is the expected answer to bad input, anything else is a finding.
template <class Parse>
int expect_data_error_at_most(Parse&& parse) {
  try {
    parse();
  } catch (const vln::DataError&) {
  }
  return 0;
}

}  // namespace vln::fuzz
