// Typed access to JSON fields with errors naming the file, the record and the field.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "vln/core/error.hpp"

namespace vln::json {

/// Where a JSON value came from, for error messages.
struct Context {
  std::string file;    ///< path of the file (or "--set", "recipe")
  std::string record;  ///< e.g. "entry 12"; empty for top level
};

const char* type_name(const nlohmann::json& value);

/// obj[key] converted to T; missing key or wrong type -> DataError naming file/record/key.
template <class T>
T get(const nlohmann::json& obj, const std::string& key, const Context& ctx,
      const char* expected) {
  if (!obj.is_object())
    throw DataError(ctx.file, ctx.record, "", std::string("expected a JSON object, got ") +
                                                  type_name(obj));
  auto it = obj.find(key);
  if (it == obj.end()) throw DataError(ctx.file, ctx.record, key, "missing (expected " +
                                                                      std::string(expected) + ")");
  try {
    return it->template get<T>();
  } catch (const nlohmann::json::exception&) {
    throw DataError(ctx.file, ctx.record, key,
                    std::string("expected ") + expected + ", got " + type_name(*it));
  }
}

/// The value of an ignored object key in a nlohmann SAX reader: call begin() when the key is
/// seen; while active(), hand every event to it - scalar() for null/bool/number/string, open()
/// for start_object/start_array, close() for their ends, keys are ignored - and it consumes the
/// value, however deeply nested, without building anything.
class SkippedValue {
 public:
  void begin() { pending_ = true; }
  bool active() const { return pending_ || depth_ > 0; }
  void scalar() { pending_ = false; }
  void open() {
    pending_ = false;
    ++depth_;
  }
  void close() { --depth_; }

 private:
  bool pending_ = false;  ///< begin() seen, the value has not started yet
  int depth_ = 0;         ///< open containers inside the skipped value
};

}  // namespace vln::json
