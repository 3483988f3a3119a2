// Error policy (one header for the whole project; see docs/DESIGN.md "Errors").
//  - Bad user data (files, recipes, CLI arguments) -> throw vln::DataError naming the file, the
//    record and the field, and what was expected. CLIs catch it, print it and exit non-zero.
//  - Invariants of our own code -> VLN_CHECK (always on, also in Release) -> vln::InternalError.
//  - Expected misses (unknown id in a lookup that may fail) -> std::optional, not exceptions.
//  - No exception escapes a worker thread: ThreadPool captures and rethrows on the caller.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>

namespace vln {

/// Base of every exception the library throws on purpose.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

/// Bad input from the user: a file, a record in it, a field of that record.
class DataError : public Error {
 public:
  /// file: path or logical source ("--set"); record: e.g. "entry 12" or "path_id 4332" ("" if
  /// none); field: the JSON key / column / flag ("" if none); problem: what was expected.
  DataError(std::string file, std::string record, std::string field, const std::string& problem);

  const std::string& file() const { return file_; }
  const std::string& record() const { return record_; }
  const std::string& field() const { return field_; }

 private:
  std::string file_, record_, field_;
};

/// A broken invariant inside vln (a bug), raised by VLN_CHECK.
class InternalError : public Error {
 public:
  explicit InternalError(const std::string& message) : Error(message) {}
};

namespace detail {
[[noreturn]] void fail_check(const char* expr, const char* file, int line, const std::string& msg);
}  // namespace detail

}  // namespace vln

/// Always-on invariant check (also in Release builds). Usage: VLN_CHECK(i < n, "i=" << i);
#define VLN_CHECK(cond, msg)                                                      \
  do {                                                                            \
    if (!(cond)) {                                                                \
      std::ostringstream vln_check_os_;                                           \
      vln_check_os_ << msg; /* NOLINT */                                          \
      ::vln::detail::fail_check(#cond, __FILE__, __LINE__, vln_check_os_.str());  \
    }                                                                             \
  } while (0)

#ifdef NDEBUG
#define VLN_DCHECK(cond, msg) \
  do {                        \
  } while (0)
#else
#define VLN_DCHECK(cond, msg) VLN_CHECK(cond, msg)
#endif
