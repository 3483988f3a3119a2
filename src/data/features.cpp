#include "vln/data/features.hpp"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

#include "cache_stamp.hpp"
#include "vln/core/error.hpp"
#include "vln/core/hash.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/core/progress.hpp"

namespace vln::data {

namespace {

constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

const std::array<std::int8_t, 256>& decode_table() {
  static const std::array<std::int8_t, 256> table = [] {
    std::array<std::int8_t, 256> t{};
    t.fill(-1);
    for (int i = 0; i < 64; ++i)
      t[static_cast<unsigned char>(kAlphabet[i])] = static_cast<std::int8_t>(i);
    return t;
  }();
  return table;
}

/// Decoded size of a padded base64 text, or nullopt-like -1 for a length not a multiple of 4.
std::ptrdiff_t decoded_size(const char* s, std::size_t n) {
  if (n % 4 != 0) return -1;
  if (n == 0) return 0;
  std::size_t pad = (s[n - 1] == '=') + (n >= 2 && s[n - 2] == '=');
  return static_cast<std::ptrdiff_t>(n / 4 * 3 - pad);
}

/// Decode into `out` (capacity >= decoded_size). Returns "" or a problem naming the offset.
std::string decode_into(const char* s, std::size_t n, std::uint8_t* out) {
  if (n % 4 != 0) return "base64 length " + std::to_string(n) + " is not a multiple of 4";
  const auto& table = decode_table();
  std::size_t o = 0;
  for (std::size_t i = 0; i < n; i += 4) {
    int v[4];
    int pad = 0;
    for (int k = 0; k < 4; ++k) {
      unsigned char c = static_cast<unsigned char>(s[i + static_cast<std::size_t>(k)]);
      if (c == '=' && i + 4 == n && k >= 2) {
        v[k] = 0;
        ++pad;
        continue;
      }
      if (pad > 0 || table[c] < 0) {
        std::ostringstream msg;
        msg << "invalid base64 character ";
        if (c >= 0x20 && c < 0x7f)
          msg << "'" << static_cast<char>(c) << "'";
        else
          msg << "0x" << std::hex << static_cast<int>(c) << std::dec;
        msg << " at offset " << i + static_cast<std::size_t>(k);
        return msg.str();
      }
      v[k] = table[c];
    }
    std::uint32_t triple =
        (static_cast<std::uint32_t>(v[0]) << 18) | (static_cast<std::uint32_t>(v[1]) << 12) |
        (static_cast<std::uint32_t>(v[2]) << 6) | static_cast<std::uint32_t>(v[3]);
    out[o++] = static_cast<std::uint8_t>(triple >> 16);
    if (pad < 2) out[o++] = static_cast<std::uint8_t>(triple >> 8);
    if (pad < 1) out[o++] = static_cast<std::uint8_t>(triple);
  }
  return "";
}

bool host_is_little_endian() {
  const std::uint32_t probe = 1;
  unsigned char first;
  std::memcpy(&first, &probe, 1);
  return first == 1;
}

/// Strict non-negative integer that writes back identically ("640", not "0640" or "+640").
bool parse_plain_int(const std::string& text, int& value) {
  if (text.empty() || text.size() > 9) return false;
  for (char c : text)
    if (c < '0' || c > '9') return false;
  if (text.size() > 1 && text[0] == '0') return false;
  value = std::stoi(text);
  return true;
}

constexpr char kCacheMagic[8] = {'V', 'L', 'N', 'F', 'E', 'A', 'T', 'C'};
// 2: keyed by the TSV's size and content hash (1 used its mtime), checksum trailer.
constexpr std::uint32_t kCacheVersion = 2;

// Everything here depends only on the TSV's bytes (no path, no time stamp), so identical TSVs
// give identical caches and a copied dataset keeps its cache.
struct CacheHeader {
  char magic[8];
  std::uint32_t version;
  std::uint32_t dim;
  std::uint64_t count;
  std::uint64_t tsv_size;
  std::uint64_t tsv_hash;  ///< XXH3_64 of the TSV's bytes
  std::int32_t image_w, image_h, vfov;
  std::uint32_t crlf;
};
static_assert(sizeof(CacheHeader) == 56, "cache header must have no padding");
// The file ends in the XXH3_64 of all bytes before it (header, keys, floats).
constexpr std::size_t kChecksumBytes = sizeof(std::uint64_t);

std::optional<std::uint64_t> file_size(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return std::nullopt;
  return static_cast<std::uint64_t>(st.st_size);
}

std::optional<CacheHeader> read_cache_header(const std::string& cache) {
  std::ifstream in(cache, std::ios::binary);
  CacheHeader h{};
  if (!in || !in.read(reinterpret_cast<char*>(&h), sizeof(h))) return std::nullopt;
  if (std::memcmp(h.magic, kCacheMagic, sizeof(h.magic)) != 0 || h.version != kCacheVersion)
    return std::nullopt;
  return h;
}

/// Parses TSV rows one line at a time (so a multi-GB file never sits in memory twice).
class TsvParser {
 public:
  /// `file_size` (0 = unknown) sizes the value array once from the first row's length, so that
  /// a multi-GB file is not copied by the array's growth (peak memory ~ the feature bytes).
  TsvParser(FeatureStore& store, std::string source, std::uint64_t file_size = 0)
      : store_(store), source_(std::move(source)), file_size_(file_size) {}

  void line(std::string& text, std::size_t line_no) {
    bool crlf = !text.empty() && text.back() == '\r';
    if (crlf) text.pop_back();
    if (text.empty()) return;  // blank lines carry no row (as Python's csv reader)
    std::array<std::size_t, 6> begin{}, end{};
    std::size_t col = 0, start = 0;
    // memchr, not a byte loop: the features column is ~400 KB of a real row.
    for (std::size_t i = 0; start <= text.size(); start = i + 1) {
      const void* tab = std::memchr(text.data() + start, '\t', text.size() - start);
      i = tab ? static_cast<std::size_t>(static_cast<const char*>(tab) - text.data()) : text.size();
      if (col >= 6) fail(line_no, 7, "", "expected 6 tab-separated columns, found more");
      begin[col] = start;
      end[col] = i;
      ++col;
    }
    if (col != 6)
      fail(line_no, static_cast<int>(col) + 1, kNames[col],
           "expected 6 tab-separated columns (scanId, viewpointId, image_w, image_h, vfov, "
           "features), found " +
               std::to_string(col));
    auto field = [&](int c) { return text.substr(begin[c], end[c] - begin[c]); };
    std::string scan = field(0), viewpoint = field(1);
    if (scan.empty()) fail(line_no, 1, kNames[0], "expected a non-empty scan id");
    if (viewpoint.empty()) fail(line_no, 2, kNames[1], "expected a non-empty viewpoint id");
    int hdr[3];
    for (int c = 2; c < 5; ++c)
      if (!parse_plain_int(field(c), hdr[c - 2]))
        fail(line_no, c + 1, kNames[c],
             "expected a plain non-negative integer, got '" + field(c) + "'");
    if (rows_ == 0) {
      store_.header.image_w = hdr[0];
      store_.header.image_h = hdr[1];
      store_.header.vfov = hdr[2];
      store_.header.line_ending = crlf ? "\r\n" : "\n";
    } else {
      const int expected[3] = {store_.header.image_w, store_.header.image_h, store_.header.vfov};
      for (int c = 0; c < 3; ++c)
        if (hdr[c] != expected[c])
          fail(line_no, c + 3, kNames[c + 2],
               "expected " + std::to_string(expected[c]) + " as on the first row, got " +
                   std::to_string(hdr[c]));
    }
    const char* b64 = text.data() + begin[5];
    std::size_t b64_len = end[5] - begin[5];
    std::ptrdiff_t bytes = decoded_size(b64, b64_len);
    if (bytes < 0)
      fail(line_no, 6, kNames[5],
           "base64 length " + std::to_string(b64_len) + " is not a multiple of 4");
    const std::size_t per_view = sizeof(float) * FeatureStore::kViews;
    if (store_.dim() == 0) {
      if (bytes == 0 || static_cast<std::size_t>(bytes) % per_view != 0)
        fail(line_no, 6, kNames[5],
             "expected base64 of float32[36][D]: " + std::to_string(bytes) +
                 " bytes is not a positive multiple of 144");
      store_ = FeatureStore(static_cast<int>(static_cast<std::size_t>(bytes) / per_view));
      // Re-apply the header parsed above (the store was just re-created).
      store_.header.image_w = hdr[0];
      store_.header.image_h = hdr[1];
      store_.header.vfov = hdr[2];
      store_.header.line_ending = crlf ? "\r\n" : "\n";
    }
    std::size_t expected_bytes = per_view * static_cast<std::size_t>(store_.dim());
    if (static_cast<std::size_t>(bytes) != expected_bytes)
      fail(line_no, 6, kNames[5],
           "expected float32[36][" + std::to_string(store_.dim()) + "] (" +
               std::to_string(expected_bytes) + " bytes, D from line " +
               std::to_string(first_line_) + "), got " + std::to_string(bytes) + " bytes");
    buffer_.resize(expected_bytes + 3);
    std::string problem = decode_into(b64, b64_len, buffer_.data());
    if (!problem.empty()) fail(line_no, 6, kNames[5], problem);
    floats_.resize(expected_bytes / sizeof(float));
    std::memcpy(floats_.data(), buffer_.data(), expected_bytes);
    if (!host_is_little_endian()) {
      for (auto& f : floats_) {
        std::uint32_t u;
        std::memcpy(&u, &f, 4);
        u = __builtin_bswap32(u);
        std::memcpy(&f, &u, 4);
      }
    }
    if (store_.find(scan, viewpoint) != nullptr)
      fail(line_no, 2, kNames[1], "duplicate row for scan " + scan + " viewpoint " + viewpoint);
    check_finite(line_no, scan, viewpoint);
    if (rows_ == 0) {
      first_line_ = line_no;
      if (file_size_ > 0)
        store_.reserve(static_cast<std::size_t>(file_size_ / (text.size() + 1)) * 101 / 100 + 1);
    }
    store_.add(scan, viewpoint, floats_.data());
    ++rows_;
  }

  std::size_t rows() const { return rows_; }

 private:
  [[noreturn]] void fail(std::size_t line_no, int column, const std::string& name,
                         const std::string& problem) const {
    std::string field = "column " + std::to_string(column);
    if (!name.empty()) field += " (" + name + ")";
    throw DataError(source_, "line " + std::to_string(line_no), field, problem);
  }

  // NaN or Inf would flow silently into every score: refuse them with the row and the element.
  void check_finite(std::size_t line_no, const std::string& scan,
                    const std::string& viewpoint) const {
    for (std::size_t i = 0; i < floats_.size(); ++i) {
      if (std::isfinite(floats_[i])) continue;
      const std::size_t dim = static_cast<std::size_t>(store_.dim());
      std::ostringstream problem;
      problem << "view " << i / dim << ", element " << i % dim
              << ": expected a finite float32, got " << floats_[i];
      throw DataError(
          source_,
          "line " + std::to_string(line_no) + " (scan " + scan + ", viewpoint " + viewpoint + ")",
          "column 6 (features)", problem.str());
    }
  }

  static constexpr const char* kNames[7] = {"scanId", "viewpointId", "image_w", "image_h",
                                            "vfov",   "features",    ""};
  FeatureStore& store_;
  std::string source_;
  std::uint64_t file_size_ = 0;
  std::size_t rows_ = 0, first_line_ = 1;
  std::vector<std::uint8_t> buffer_;
  std::vector<float> floats_;
};

/// Parses the TSV at `path` block by block (a multi-GB file never sits in memory whole) and
/// hashes its bytes on the way, for the cache key.
FeatureStore parse_tsv_file(const std::string& path, std::uint64_t size, std::uint64_t& tsv_hash) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw DataError(path, "", "", "cannot open feature TSV");
  FeatureStore store;
  TsvParser parser(store, path, size);
  hash::Hasher hasher;
  ProgressBar bar("features " + path, static_cast<std::int64_t>(size >> 20), "MB",
                  size > (64u << 20));
  std::vector<char> block(std::size_t{4} << 20);
  std::string line;
  std::size_t line_no = 0;
  std::uint64_t consumed = 0;
  while (in) {
    in.read(block.data(), static_cast<std::streamsize>(block.size()));
    const auto got = static_cast<std::size_t>(in.gcount());
    hasher.update(block.data(), got);
    consumed += got;
    for (std::size_t pos = 0; pos < got;) {
      const void* nl = std::memchr(block.data() + pos, '\n', got - pos);
      const std::size_t end =
          nl ? static_cast<std::size_t>(static_cast<const char*>(nl) - block.data()) : got;
      line.append(block.data() + pos, end - pos);
      pos = end + 1;
      if (nl == nullptr) break;  // the line continues in the next block
      parser.line(line, ++line_no);
      line.clear();
    }
    bar.set(static_cast<std::int64_t>(consumed >> 20));
  }
  if (in.bad()) throw DataError(path, "", "", "read failed");
  if (!line.empty()) parser.line(line, ++line_no);  // last line without a newline
  bar.finish();
  if (parser.rows() == 0) throw DataError(path, "", "", "no feature rows (empty TSV)");
  tsv_hash = hasher.digest();
  return store;
}

/// The cache beside `tsv` if it was built from a TSV with these bytes and its checksum holds;
/// a corrupt cache is reported and left to be rebuilt, a stale one rebuilt quietly.
/// The TSV is re-hashed unless its stamp (cache_stamp.hpp) says it has not changed since it was.
std::optional<FeatureStore> read_matching_cache(const std::string& tsv, std::uint64_t tsv_size,
                                                const std::string& cache) {
  const std::optional<CacheHeader> h = read_cache_header(cache);
  if (!h || h->tsv_size != tsv_size) return std::nullopt;
  const bool stamped = cache_stamp::matches(tsv, cache, h->tsv_hash);
  const std::optional<cache_stamp::FileId> before = cache_stamp::identify(tsv);
  if (!stamped && (!before || h->tsv_hash != hash::file_hash(tsv))) return std::nullopt;
  try {
    FeatureStore store = FeatureStore::read_cache(cache);
    if (!stamped) cache_stamp::write(tsv, *before, cache, h->tsv_hash);
    return store;
  } catch (const DataError& e) {
    VLN_WARN("ignoring the corrupt feature cache (" << e.what() << "); rebuilding it from " << tsv);
    return std::nullopt;
  }
}

}  // namespace

std::string base64_encode(const void* data, std::size_t bytes) {
  const auto* p = static_cast<const std::uint8_t*>(data);
  std::string out;
  out.reserve((bytes + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 3 <= bytes; i += 3) {
    std::uint32_t t = (static_cast<std::uint32_t>(p[i]) << 16) |
                      (static_cast<std::uint32_t>(p[i + 1]) << 8) | p[i + 2];
    out += kAlphabet[(t >> 18) & 63];
    out += kAlphabet[(t >> 12) & 63];
    out += kAlphabet[(t >> 6) & 63];
    out += kAlphabet[t & 63];
  }
  std::size_t rest = bytes - i;
  if (rest > 0) {
    std::uint32_t t = static_cast<std::uint32_t>(p[i]) << 16;
    if (rest == 2) t |= static_cast<std::uint32_t>(p[i + 1]) << 8;
    out += kAlphabet[(t >> 18) & 63];
    out += kAlphabet[(t >> 12) & 63];
    out += rest == 2 ? kAlphabet[(t >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

std::vector<std::uint8_t> base64_decode(const std::string& text) {
  std::ptrdiff_t n = decoded_size(text.data(), text.size());
  if (n < 0)
    throw DataError("base64", "", "",
                    "length " + std::to_string(text.size()) + " is not a multiple of 4");
  std::vector<std::uint8_t> out(static_cast<std::size_t>(n) + 3);
  std::string problem = decode_into(text.data(), text.size(), out.data());
  if (!problem.empty()) throw DataError("base64", "", "", problem);
  out.resize(static_cast<std::size_t>(n));
  return out;
}

const float* FeatureStore::find(const std::string& scan, const std::string& viewpoint) const {
  auto it = index_.find(scan + "_" + viewpoint);
  return it == index_.end() ? nullptr : row(it->second);
}

const float* FeatureStore::at(const std::string& scan, const std::string& viewpoint) const {
  const float* p = find(scan, viewpoint);
  if (p == nullptr)
    throw DataError(source_.empty() ? "feature store" : source_, "key " + scan + "_" + viewpoint,
                    "", "no features for viewpoint " + viewpoint + " of scan " + scan);
  return p;
}

void FeatureStore::add_key(const std::string& scan, const std::string& viewpoint) {
  std::string key = scan + "_" + viewpoint;
  VLN_CHECK(index_.emplace(key, keys_.size()).second, "duplicate feature key " << key);
  scans_.push_back(scan);
  viewpoints_.push_back(viewpoint);
  keys_.push_back(std::move(key));
}

void FeatureStore::reserve(std::size_t rows) {
  if (mapping_ == nullptr) values_.reserve(rows * row_floats());
}

void FeatureStore::add(const std::string& scan, const std::string& viewpoint, const float* views) {
  VLN_CHECK(dim_ > 0, "FeatureStore::add on a store without a dimension");
  if (mapping_) {  // a mapped store grows on the heap
    values_.assign(mapped_values_, mapped_values_ + keys_.size() * row_floats());
    mapping_.reset();
    mapped_values_ = nullptr;
  }
  add_key(scan, viewpoint);
  values_.insert(values_.end(), views, views + row_floats());
}

FeatureStore FeatureStore::parse_tsv(const std::string& text, const std::string& source) {
  FeatureStore store;
  TsvParser parser(store, source);
  std::size_t line_no = 0, pos = 0;
  std::string line;
  while (pos < text.size()) {
    std::size_t nl = text.find('\n', pos);
    if (nl == std::string::npos) nl = text.size();
    line.assign(text, pos, nl - pos);
    parser.line(line, ++line_no);
    pos = nl + 1;
  }
  if (parser.rows() == 0) throw DataError(source, "", "", "no feature rows (empty TSV)");
  store.source_ = source;
  return store;
}

FeatureStore FeatureStore::read_tsv(const std::string& path, bool use_cache) {
  const std::optional<std::uint64_t> size = file_size(path);
  if (!size) throw DataError(path, "", "", "cannot open feature TSV");
  const std::string cache = cache_path(path);
  if (use_cache) {
    if (std::optional<FeatureStore> cached = read_matching_cache(path, *size, cache)) {
      cached->source_ = path;
      return std::move(*cached);
    }
  }
  const std::optional<cache_stamp::FileId> before = cache_stamp::identify(path);
  std::uint64_t tsv_hash = 0;
  FeatureStore store = parse_tsv_file(path, *size, tsv_hash);
  store.source_ = path;
  if (use_cache) {
    try {
      store.write_cache(cache, *size, tsv_hash);
      if (before) cache_stamp::write(path, *before, cache, tsv_hash);
    } catch (const DataError& e) {
      VLN_WARN("feature cache not written (" << e.what() << "); the TSV will be parsed again");
    }
  }
  return store;
}

std::string FeatureStore::to_tsv() const {
  std::string out;
  const std::size_t bytes = row_floats() * sizeof(float);
  out.reserve(keys_.size() * (bytes / 3 * 4 + 100));
  std::vector<float> le(row_floats());
  std::string head = "\t" + std::to_string(header.image_w) + "\t" + std::to_string(header.image_h) +
                     "\t" + std::to_string(header.vfov) + "\t";
  for (std::size_t r = 0; r < keys_.size(); ++r) {
    const float* values = row(r);
    if (!host_is_little_endian()) {
      for (std::size_t i = 0; i < le.size(); ++i) {
        std::uint32_t u;
        std::memcpy(&u, values + i, 4);
        u = __builtin_bswap32(u);
        std::memcpy(&le[i], &u, 4);
      }
      values = le.data();
    }
    out += scans_[r];
    out += '\t';
    out += viewpoints_[r];
    out += head;
    out += base64_encode(values, bytes);
    out += header.line_ending;
  }
  return out;
}

void FeatureStore::write_tsv(const std::string& path) const {
  io::write_file_atomic(path, to_tsv());
}

void FeatureStore::write_tsv_and_cache(const std::string& path) const {
  const std::string text = to_tsv();
  io::write_file_atomic(path, text);
  write_cache(cache_path(path), text.size(), hash::content_hash(text));
}

void FeatureStore::write_cache(const std::string& path, std::uint64_t tsv_size,
                               std::uint64_t tsv_hash) const {
  CacheHeader h{};
  std::memcpy(h.magic, kCacheMagic, sizeof(h.magic));
  h.version = kCacheVersion;
  h.dim = static_cast<std::uint32_t>(dim_);
  h.count = keys_.size();
  h.tsv_size = tsv_size;
  h.tsv_hash = tsv_hash;
  h.image_w = header.image_w;
  h.image_h = header.image_h;
  h.vfov = header.vfov;
  h.crlf = header.line_ending == "\r\n" ? 1 : 0;
  std::string bytes(reinterpret_cast<const char*>(&h), sizeof(h));
  auto put_string = [&bytes](const std::string& s) {
    std::uint32_t n = static_cast<std::uint32_t>(s.size());
    bytes.append(reinterpret_cast<const char*>(&n), sizeof(n));
    bytes += s;
  };
  for (std::size_t r = 0; r < keys_.size(); ++r) {
    put_string(scans_[r]);
    put_string(viewpoints_[r]);
  }
  bytes.append((8 - bytes.size() % 8) % 8, '\0');  // float block 8-byte aligned
  // The float block is written from where it lies, not appended to `bytes`: a copy of it
  // doubled the first load's peak memory and time at the official TSV's size.
  const std::string_view floats(reinterpret_cast<const char*>(values()),
                                keys_.size() * row_floats() * sizeof(float));
  hash::Hasher hasher;
  hasher.update(bytes);
  hasher.update(floats);
  const std::uint64_t checksum = hasher.digest();
  const std::string_view tail(reinterpret_cast<const char*>(&checksum), sizeof(checksum));
  // Not fsynced: a cache damaged by a crash fails its checksum and is rebuilt, and an fsync of
  // the official 3 GB took longer than parsing the TSV.
  io::write_file_atomic(path, {bytes, floats, tail}, /*durable=*/false);
}

namespace {

// A whole file mapped read-only; empty files are not mapped (size 0, data nullptr).
struct MappedFile {
  std::shared_ptr<const void> mapping;
  const char* data = nullptr;
  std::uint64_t size = 0;
};

MappedFile map_file(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw DataError(path, "", "", "cannot open feature cache");
  struct stat st {};
  MappedFile file;
  int map_error = 0;
  if (::fstat(fd, &st) == 0 && st.st_size > 0) {
    file.size = static_cast<std::uint64_t>(st.st_size);
    // MAP_POPULATE: the checksum reads every page anyway; mapping them in one call is several
    // times cheaper than one page fault per 4 KiB (~0.8 s for a 0.8 GB cache without it).
    void* base = ::mmap(nullptr, file.size, PROT_READ, MAP_PRIVATE | MAP_POPULATE, fd, 0);
    if (base == MAP_FAILED) {
      map_error = errno;
    } else {
      const std::size_t length = file.size;
      file.mapping = std::shared_ptr<const void>(
          base, [length](const void* p) { ::munmap(const_cast<void*>(p), length); });
      file.data = static_cast<const char*>(base);
    }
  }
  ::close(fd);
  if (file.size > 0 && file.data == nullptr)
    throw DataError(path, "", "",
                    std::string("cannot map feature cache: ") + std::strerror(map_error));
  return file;
}

}  // namespace

FeatureStore FeatureStore::read_cache(const std::string& path) {
  const MappedFile file = map_file(path);
  CacheHeader h{};
  if (file.size < sizeof(h) + kChecksumBytes) {
    throw DataError(path, "", "header", "not a vln feature cache (bad magic)");
  }
  std::memcpy(&h, file.data, sizeof(h));
  if (std::memcmp(h.magic, kCacheMagic, sizeof(h.magic)) != 0)
    throw DataError(path, "", "header", "not a vln feature cache (bad magic)");
  if (h.version != kCacheVersion)
    throw DataError(path, "", "version",
                    "unsupported cache version " + std::to_string(h.version) + " (expected " +
                        std::to_string(kCacheVersion) + ")");
  if (h.dim == 0 || h.dim > (1u << 20)) throw DataError(path, "", "dim", "invalid dimension");
  FeatureStore store(static_cast<int>(h.dim));
  store.header.image_w = h.image_w;
  store.header.image_h = h.image_h;
  store.header.vfov = h.vfov;
  store.header.line_ending = h.crlf ? "\r\n" : "\n";
  const std::uint64_t payload_end = file.size - kChecksumBytes;
  std::uint64_t offset = sizeof(h);
  auto get_string = [&](std::string& s) {
    std::uint32_t n = 0;
    if (offset + 4 > payload_end) throw DataError(path, "", "keys", "truncated cache");
    std::memcpy(&n, file.data + offset, sizeof(n));
    if (offset + 4 + n > payload_end) throw DataError(path, "", "keys", "truncated cache");
    s.assign(file.data + offset + 4, n);
    offset += 4 + n;
  };
  std::string scan, viewpoint;
  for (std::uint64_t r = 0; r < h.count; ++r) {
    get_string(scan);
    get_string(viewpoint);
    if (store.index_.count(scan + "_" + viewpoint) != 0)
      throw DataError(path, "", "keys", "duplicate key " + scan + "_" + viewpoint);
    store.add_key(scan, viewpoint);
  }
  offset += (8 - offset % 8) % 8;  // the float block is 8-byte aligned in the file
  if (offset > payload_end) throw DataError(path, "", "values", "truncated cache");
  const std::uint64_t value_bytes = h.count * FeatureStore::kViews * h.dim * sizeof(float);
  if (offset + value_bytes != payload_end)
    throw DataError(path, "", "values",
                    "cache size mismatch: expected " +
                        std::to_string(offset + value_bytes + kChecksumBytes) +
                        " bytes, file has " + std::to_string(file.size));
  std::uint64_t stored = 0;
  std::memcpy(&stored, file.data + payload_end, sizeof(stored));
  const std::uint64_t computed =
      hash::content_hash(std::string_view(file.data, static_cast<std::size_t>(payload_end)));
  if (stored != computed)
    throw DataError(path, "", "checksum",
                    "the contents do not match the stored checksum (expected " +
                        hash::to_hex(stored) + ", computed " + hash::to_hex(computed) +
                        "): the cache is corrupt");
  store.mapping_ = file.mapping;
  store.mapped_values_ = reinterpret_cast<const float*>(file.data + offset);
  store.source_ = path;
  return store;
}

bool FeatureStore::cache_is_fresh(const std::string& tsv_path, const std::string& cache) {
  const std::optional<std::uint64_t> size = file_size(tsv_path);
  const std::optional<CacheHeader> h = read_cache_header(cache);
  if (!size || !h || h->tsv_size != *size) return false;
  try {
    return h->tsv_hash == hash::file_hash(tsv_path);
  } catch (const DataError&) {
    return false;
  }
}

}  // namespace vln::data
