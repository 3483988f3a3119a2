#include "feature_cache.hpp"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <string_view>

#include "vln/core/error.hpp"

namespace vln::data::feature_cache {

namespace {

constexpr char kMagic[8] = {'V', 'L', 'N', 'F', 'E', 'A', 'T', 'C'};
// 3: the float block first, at a fixed offset (2 had the keys first, so the count and every key
// had to be known before a value could be written); 2 keyed the cache by content hash.
constexpr std::uint32_t kVersion = 3;

struct Header {
  char magic[8];
  std::uint32_t version;
  std::uint32_t dim;
  std::uint64_t count;
  std::uint64_t tsv_size;
  std::uint64_t tsv_hash;  ///< XXH3_64 of the TSV's bytes
  std::int32_t image_w, image_h, vfov;
  std::uint32_t crlf;
};
static_assert(sizeof(Header) == 56, "cache header must have no padding");
static_assert(sizeof(Header) <= kValuesOffset, "the header must fit before the float block");
constexpr std::size_t kChecksumBytes = sizeof(std::uint64_t);

std::size_t row_bytes(std::uint32_t dim) {
  return sizeof(float) * FeatureStore::kViews * static_cast<std::size_t>(dim);
}

std::string key_bytes(const std::vector<std::string>& scans,
                      const std::vector<std::string>& viewpoints) {
  std::string bytes;
  auto put = [&bytes](const std::string& s) {
    const auto n = static_cast<std::uint32_t>(s.size());
    bytes.append(reinterpret_cast<const char*>(&n), sizeof(n));
    bytes += s;
  };
  for (std::size_t r = 0; r < scans.size(); ++r) {
    put(scans[r]);
    put(viewpoints[r]);
  }
  return bytes;
}

std::uint64_t checksum_of(const char* file, std::uint64_t payload_end) {
  hash::Hasher hasher;
  hasher.update(file + kValuesOffset, payload_end - kValuesOffset);
  hasher.update(file, kValuesOffset);
  return hasher.digest();
}

}  // namespace

std::optional<Key> read_key(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return std::nullopt;
  Header h{};
  const ssize_t got = ::pread(fd, &h, sizeof(h), 0);
  ::close(fd);
  if (got != static_cast<ssize_t>(sizeof(h)) || std::memcmp(h.magic, kMagic, sizeof(kMagic)) != 0 ||
      h.version != kVersion)
    return std::nullopt;
  return Key{h.tsv_size, h.tsv_hash};
}

Mapping map(int fd, const std::string& path) {
  struct stat st {};
  if (::fstat(fd, &st) != 0)
    throw DataError(path, "", "",
                    std::string("cannot stat feature cache: ") + std::strerror(errno));
  Mapping file;
  if (st.st_size == 0) return file;
  file.size = static_cast<std::uint64_t>(st.st_size);
  // MAP_POPULATE: the checksum reads every page anyway; mapping them in one call is several
  // times cheaper than one page fault per 4 KiB (~0.8 s for a 0.8 GB cache without it).
  void* base = ::mmap(nullptr, file.size, PROT_READ, MAP_PRIVATE | MAP_POPULATE, fd, 0);
  if (base == MAP_FAILED)
    throw DataError(path, "", "", std::string("cannot map feature cache: ") + std::strerror(errno));
  const std::size_t length = file.size;
  file.pages = std::shared_ptr<const void>(
      base, [length](const void* p) { ::munmap(const_cast<void*>(p), length); });
  file.data = static_cast<const char*>(base);
  return file;
}

Writer::Writer(const std::string& path, int dim)
    : path_(path),
      file_(path),
      row_bytes_(row_bytes(static_cast<std::uint32_t>(dim))),
      dim_(static_cast<std::uint32_t>(dim)) {
  file_.append(std::string(kValuesOffset, '\0'));  // the header, once the count is known
}

void Writer::add_row(const float* values) {
  const std::string_view bytes(reinterpret_cast<const char*>(values), row_bytes_);
  file_.append(bytes);
  checksum_.update(bytes);
  ++rows_;
}

std::vector<float> Writer::read_back() const {
  std::vector<float> values(rows_ * row_bytes_ / sizeof(float));
  auto* out = reinterpret_cast<char*>(values.data());
  const std::size_t total = values.size() * sizeof(float);
  for (std::size_t done = 0; done < total;) {
    const ssize_t n =
        ::pread(file_.fd(), out + done, total - done, static_cast<off_t>(kValuesOffset + done));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0)
      throw DataError(path_, "", "",
                      std::string("cannot read back the rows written: ") +
                          (n < 0 ? std::strerror(errno) : "the file is shorter"));
    done += static_cast<std::size_t>(n);
  }
  return values;
}

void Writer::finish(const std::vector<std::string>& scans,
                    const std::vector<std::string>& viewpoints, const FeatureHeader& header,
                    Key key) {
  VLN_CHECK(scans.size() == rows_ && viewpoints.size() == rows_,
            "feature cache: " << scans.size() << " keys for " << rows_ << " rows");
  const std::string keys = key_bytes(scans, viewpoints);
  file_.append(keys);
  checksum_.update(keys);
  Header h{};
  std::memcpy(h.magic, kMagic, sizeof(h.magic));
  h.version = kVersion;
  h.dim = dim_;
  h.count = rows_;
  h.tsv_size = key.tsv_size;
  h.tsv_hash = key.tsv_hash;
  h.image_w = header.image_w;
  h.image_h = header.image_h;
  h.vfov = header.vfov;
  h.crlf = header.line_ending == "\r\n" ? 1 : 0;
  std::string block(kValuesOffset, '\0');
  std::memcpy(block.data(), &h, sizeof(h));
  checksum_.update(block);
  file_.write_at(0, block);
  const std::uint64_t checksum = checksum_.digest();
  file_.append(std::string_view(reinterpret_cast<const char*>(&checksum), sizeof(checksum)));
  // Not fsynced: a cache damaged by a crash fails its checksum and is rebuilt, and an fsync of
  // the official 3 GB took longer than parsing the TSV.
  file_.commit(/*durable=*/false);
}

Mapping Writer::map_finished() const {
  return map(file_.fd(), path_);
}

Contents read(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw DataError(path, "", "", "cannot open feature cache");
  Contents out;
  try {
    out.file = map(fd, path);
  } catch (...) {
    ::close(fd);
    throw;
  }
  ::close(fd);
  const char* data = out.file.data;
  const std::uint64_t size = out.file.size;
  Header h{};
  if (size < kValuesOffset + kChecksumBytes)
    throw DataError(path, "", "header", "not a vln feature cache (bad magic)");
  std::memcpy(&h, data, sizeof(h));
  if (std::memcmp(h.magic, kMagic, sizeof(h.magic)) != 0)
    throw DataError(path, "", "header", "not a vln feature cache (bad magic)");
  if (h.version != kVersion)
    throw DataError(path, "", "version",
                    "unsupported cache version " + std::to_string(h.version) + " (expected " +
                        std::to_string(kVersion) + ")");
  if (h.dim == 0 || h.dim > (1u << 20)) throw DataError(path, "", "dim", "invalid dimension");
  const std::uint64_t payload_end = size - kChecksumBytes;
  const std::uint64_t room = payload_end - kValuesOffset;
  if (h.count > room / row_bytes(h.dim))  // checked before multiplying: no overflow
    throw DataError(path, "", "values",
                    "truncated cache: " + std::to_string(h.count) + " rows of " +
                        std::to_string(row_bytes(h.dim)) + " bytes do not fit in " +
                        std::to_string(size) + " bytes");
  std::uint64_t offset = kValuesOffset + h.count * row_bytes(h.dim);
  auto get_string = [&](std::string& s) {
    std::uint32_t n = 0;
    if (offset + 4 > payload_end) throw DataError(path, "", "keys", "truncated cache");
    std::memcpy(&n, data + offset, sizeof(n));
    if (offset + 4 + n > payload_end) throw DataError(path, "", "keys", "truncated cache");
    s.assign(data + offset + 4, n);
    offset += 4 + n;
  };
  out.scans.resize(h.count);
  out.viewpoints.resize(h.count);
  for (std::uint64_t r = 0; r < h.count; ++r) {
    get_string(out.scans[r]);
    get_string(out.viewpoints[r]);
  }
  if (offset != payload_end)
    throw DataError(
        path, "", "keys",
        std::to_string(payload_end - offset) + " bytes after the last key (expected the checksum)");
  std::uint64_t stored = 0;
  std::memcpy(&stored, data + payload_end, sizeof(stored));
  const std::uint64_t computed = checksum_of(data, payload_end);
  if (stored != computed)
    throw DataError(path, "", "checksum",
                    "the contents do not match the stored checksum (expected " +
                        hash::to_hex(stored) + ", computed " + hash::to_hex(computed) +
                        "): the cache is corrupt");
  out.dim = static_cast<int>(h.dim);
  out.header.image_w = h.image_w;
  out.header.image_h = h.image_h;
  out.header.vfov = h.vfov;
  out.header.line_ending = h.crlf ? "\r\n" : "\n";
  out.values = reinterpret_cast<const float*>(data + kValuesOffset);
  return out;
}

}  // namespace vln::data::feature_cache
