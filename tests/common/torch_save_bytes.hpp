// torch.save files written byte by byte, as Python's pickler (protocol 2) and torch.save's
// legacy format emit them: for tests of the reader and of imports, without Python.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace vln::test::torch_save_bytes {

inline std::string unicode(const std::string& s) {
  std::string out = "X";
  const auto n = static_cast<std::uint32_t>(s.size());
  out.append(reinterpret_cast<const char*>(&n), 4);
  return out + s;
}
inline std::string global(const std::string& module, const std::string& name) {
  return "c" + module + "\n" + name + "\n";
}
inline std::string int1(int v) {
  return std::string("K") + static_cast<char>(v);
}
inline std::string long8(std::int64_t v) {  // LONG1 of 8 bytes
  std::string out = "\x8a\x08";
  out.append(reinterpret_cast<const char*>(&v), 8);
  return out;
}
inline std::string ordered_dict() {
  return global("collections", "OrderedDict") + ")R";
}

// _rebuild_tensor_v2(persistent storage `key` of `count` elements, 0, (count,), (1,), False,
// OrderedDict()).
inline std::string tensor(const std::string& storage_type, const std::string& key,
                          std::int64_t count) {
  const std::string pid = "(" + unicode("storage") + global("torch", storage_type) + unicode(key) +
                          unicode("cpu") + long8(count) + "N" + "tQ";
  return global("torch._utils", "_rebuild_tensor_v2") + "(" + pid + int1(0) + long8(count) +
         "\x85" + int1(1) + "\x85" + "\x89" + ordered_dict() + "tR";
}

// The legacy layout: magic number, protocol version, system info, the object, the storage keys,
// then each storage's element count and bytes.
inline std::string legacy_file(const std::string& object_ops, const std::vector<std::string>& keys,
                               const std::string& storage_bytes) {
  std::string out = "\x80\x02\x8a\x0a";
  out += std::string("\x6c\xfc\x9c\x46\xf9\x20\x6a\xa8\x50\x19", 10) + ".";
  out += "\x80\x02M\xe9\x03.";  // 1001
  out += "\x80\x02}.";
  out += "\x80\x02" + object_ops + ".";
  out += "\x80\x02](";
  for (const auto& k : keys) out += unicode(k);
  out += "e.";
  return out + storage_bytes;
}

inline std::string floats(const std::vector<float>& values) {
  const std::int64_t n = static_cast<std::int64_t>(values.size());
  std::string out(reinterpret_cast<const char*>(&n), 8);
  out.append(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(float));
  return out;
}
inline std::string doubles(const std::vector<double>& values) {
  const std::int64_t n = static_cast<std::int64_t>(values.size());
  std::string out(reinterpret_cast<const char*>(&n), 8);
  out.append(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(double));
  return out;
}

/// A plain dict (EMPTY_DICT, MARK, key value ..., SETITEMS) of already-pickled values.
inline std::string dict(const std::vector<std::pair<std::string, std::string>>& items) {
  std::string out = "}(";
  for (const auto& [key, value] : items) out += unicode(key) + value;
  return out + "u";
}

}  // namespace vln::test::torch_save_bytes
