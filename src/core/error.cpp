#include "vln/core/error.hpp"

namespace vln {

namespace {
std::string format_data_error(const std::string& file, const std::string& record,
                              const std::string& field, const std::string& problem) {
  std::string out = file.empty() ? std::string("<input>") : file;
  if (!record.empty()) out += ": " + record;
  if (!field.empty()) out += ": field '" + field + "'";
  out += ": " + problem;
  return out;
}
}  // namespace

DataError::DataError(std::string file, std::string record, std::string field,
                     const std::string& problem)
    : Error(format_data_error(file, record, field, problem)),
      file_(std::move(file)),
      record_(std::move(record)),
      field_(std::move(field)) {}

namespace detail {
void fail_check(const char* expr, const char* file, int line, const std::string& msg) {
  std::ostringstream os;
  os << "internal check failed: " << expr << " at " << file << ":" << line;
  if (!msg.empty()) os << " (" << msg << ")";
  throw InternalError(os.str());
}
}  // namespace detail

}  // namespace vln
