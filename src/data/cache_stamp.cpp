#include "cache_stamp.hpp"

#include <sys/stat.h>

#include <cstring>
#include <ctime>
#include <fstream>
#include <optional>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"

namespace vln::data::cache_stamp {

namespace {

constexpr char kMagic[8] = {'V', 'L', 'N', 'S', 'T', 'A', 'M', 'P'};

struct Stamp {
  char magic[8];
  std::uint64_t tsv_hash;
  FileId tsv, cache;
};
static_assert(sizeof(Stamp) == 8 + 8 + 2 * 40, "stamp must have no padding");

std::int64_t nanoseconds(const timespec& t) {
  return static_cast<std::int64_t>(t.tv_sec) * 1000000000 + t.tv_nsec;
}

std::int64_t now_ns() {
  timespec t{};
  ::clock_gettime(CLOCK_REALTIME, &t);
  return nanoseconds(t);
}

}  // namespace

std::optional<FileId> identify(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return std::nullopt;
  return FileId{static_cast<std::uint64_t>(st.st_dev), static_cast<std::uint64_t>(st.st_ino),
                static_cast<std::uint64_t>(st.st_size), nanoseconds(st.st_mtim),
                nanoseconds(st.st_ctim)};
}

std::string stamp_path(const std::string& cache) {
  return cache + ".stamp";
}

bool matches(const std::string& tsv, const std::string& cache, std::uint64_t tsv_hash) {
  std::ifstream in(stamp_path(cache), std::ios::binary);
  Stamp s{};
  if (!in || !in.read(reinterpret_cast<char*>(&s), sizeof(s))) return false;
  if (std::memcmp(s.magic, kMagic, sizeof(kMagic)) != 0 || s.tsv_hash != tsv_hash) return false;
  const std::optional<FileId> t = identify(tsv), c = identify(cache);
  return t && c && *t == s.tsv && *c == s.cache;
}

bool write(const std::string& tsv, const FileId& tsv_before, const std::string& cache,
           std::uint64_t tsv_hash) {
  const std::optional<FileId> t = identify(tsv), c = identify(cache);
  if (!t || !c || !(*t == tsv_before)) return false;
  const auto racy_ns = static_cast<std::int64_t>(kRacySeconds * 1e9);
  const std::int64_t now = now_ns();
  if (now - t->mtime_ns < racy_ns || now - t->ctime_ns < racy_ns) return false;
  Stamp s{};
  std::memcpy(s.magic, kMagic, sizeof(kMagic));
  s.tsv_hash = tsv_hash;
  s.tsv = *t;
  s.cache = *c;
  try {
    io::write_file_atomic(stamp_path(cache),
                          {std::string_view(reinterpret_cast<const char*>(&s), sizeof(s))},
                          /*durable=*/false);
  } catch (const DataError&) {
    return false;
  }
  return true;
}

}  // namespace vln::data::cache_stamp
