#include "vln/data/features.hpp"

#include <sys/stat.h>

#include <array>
#include <cstring>
#include <fstream>
#include <sstream>

#include "vln/core/error.hpp"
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
    for (int i = 0; i < 64; ++i) t[static_cast<unsigned char>(kAlphabet[i])] = static_cast<std::int8_t>(i);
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
  if (n % 4 != 0)
    return "base64 length " + std::to_string(n) + " is not a multiple of 4";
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
        if (c >= 0x20 && c < 0x7f) msg << "'" << static_cast<char>(c) << "'";
        else msg << "0x" << std::hex << static_cast<int>(c) << std::dec;
        msg << " at offset " << i + static_cast<std::size_t>(k);
        return msg.str();
      }
      v[k] = table[c];
    }
    std::uint32_t triple = (static_cast<std::uint32_t>(v[0]) << 18) |
                           (static_cast<std::uint32_t>(v[1]) << 12) |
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
constexpr std::uint32_t kCacheVersion = 1;

struct CacheHeader {
  char magic[8];
  std::uint32_t version;
  std::uint32_t dim;
  std::uint64_t count;
  std::uint64_t tsv_size;
  std::int64_t tsv_mtime_ns;
  std::int32_t image_w, image_h, vfov;
  std::uint32_t crlf;
};

bool stat_file(const std::string& path, std::uint64_t& size, std::int64_t& mtime_ns) {
  struct stat st{};
  if (::stat(path.c_str(), &st) != 0) return false;
  size = static_cast<std::uint64_t>(st.st_size);
  mtime_ns = static_cast<std::int64_t>(st.st_mtim.tv_sec) * 1000000000LL + st.st_mtim.tv_nsec;
  return true;
}

/// Parses TSV rows one line at a time (so a multi-GB file never sits in memory twice).
class TsvParser {
 public:
  TsvParser(FeatureStore& store, std::string source) : store_(store), source_(std::move(source)) {}

  void line(std::string& text, std::size_t line_no) {
    bool crlf = !text.empty() && text.back() == '\r';
    if (crlf) text.pop_back();
    if (text.empty()) return;  // blank lines carry no row (as Python's csv reader)
    std::array<std::size_t, 6> begin{}, end{};
    std::size_t col = 0, start = 0;
    for (std::size_t i = 0; i <= text.size(); ++i) {
      if (i == text.size() || text[i] == '\t') {
        if (col >= 6) fail(line_no, 7, "", "expected 6 tab-separated columns, found more");
        begin[col] = start;
        end[col] = i;
        ++col;
        start = i + 1;
      }
    }
    if (col != 6)
      fail(line_no, static_cast<int>(col) + 1, kNames[col],
           "expected 6 tab-separated columns (scanId, viewpointId, image_w, image_h, vfov, "
           "features), found " + std::to_string(col));
    auto field = [&](int c) { return text.substr(begin[c], end[c] - begin[c]); };
    std::string scan = field(0), viewpoint = field(1);
    if (scan.empty()) fail(line_no, 1, kNames[0], "expected a non-empty scan id");
    if (viewpoint.empty()) fail(line_no, 2, kNames[1], "expected a non-empty viewpoint id");
    int hdr[3];
    for (int c = 2; c < 5; ++c)
      if (!parse_plain_int(field(c), hdr[c - 2]))
        fail(line_no, c + 1, kNames[c], "expected a plain non-negative integer, got '" + field(c) + "'");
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
    if (rows_ == 0) first_line_ = line_no;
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

  static constexpr const char* kNames[7] = {"scanId", "viewpointId", "image_w", "image_h",
                                            "vfov",   "features",    ""};
  FeatureStore& store_;
  std::string source_;
  std::size_t rows_ = 0, first_line_ = 1;
  std::vector<std::uint8_t> buffer_;
  std::vector<float> floats_;
};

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

void FeatureStore::add(const std::string& scan, const std::string& viewpoint, const float* views) {
  VLN_CHECK(dim_ > 0, "FeatureStore::add on a store without a dimension");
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
  std::uint64_t size = 0;
  std::int64_t mtime = 0;
  if (!stat_file(path, size, mtime)) throw DataError(path, "", "", "cannot open feature TSV");
  std::string cache = cache_path(path);
  if (use_cache && cache_is_fresh(path, cache)) {
    try {
      FeatureStore store = read_cache(cache);
      store.source_ = path;
      return store;
    } catch (const DataError& e) {
      VLN_WARN("ignoring unreadable feature cache: " << e.what());
    }
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw DataError(path, "", "", "cannot open feature TSV");
  FeatureStore store;
  TsvParser parser(store, path);
  ProgressBar bar("features " + path, static_cast<std::int64_t>(size >> 20), "MB",
                  size > (64u << 20));
  std::string line;
  std::size_t line_no = 0;
  std::uint64_t consumed = 0;
  while (std::getline(in, line)) {
    consumed += line.size() + 1;
    parser.line(line, ++line_no);
    if ((line_no & 255) == 0) bar.set(static_cast<std::int64_t>(consumed >> 20));
  }
  bar.finish();
  if (parser.rows() == 0) throw DataError(path, "", "", "no feature rows (empty TSV)");
  store.source_ = path;
  if (use_cache) {
    try {
      store.write_cache(cache, size, mtime);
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

void FeatureStore::write_tsv(const std::string& path) const { io::write_file_atomic(path, to_tsv()); }

void FeatureStore::write_cache(const std::string& path, std::uint64_t tsv_size,
                               std::int64_t tsv_mtime_ns) const {
  CacheHeader h{};
  std::memcpy(h.magic, kCacheMagic, sizeof(h.magic));
  h.version = kCacheVersion;
  h.dim = static_cast<std::uint32_t>(dim_);
  h.count = keys_.size();
  h.tsv_size = tsv_size;
  h.tsv_mtime_ns = tsv_mtime_ns;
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
  bytes.append(reinterpret_cast<const char*>(values_.data()), values_.size() * sizeof(float));
  io::write_file_atomic(path, bytes);
}

FeatureStore FeatureStore::read_cache(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw DataError(path, "", "", "cannot open feature cache");
  in.seekg(0, std::ios::end);
  const auto file_size = static_cast<std::uint64_t>(in.tellg());
  in.seekg(0);
  CacheHeader h{};
  if (file_size < sizeof(h) || !in.read(reinterpret_cast<char*>(&h), sizeof(h)) ||
      std::memcmp(h.magic, kCacheMagic, sizeof(h.magic)) != 0)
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
  std::uint64_t offset = sizeof(h);
  auto get_string = [&](std::string& s) {
    std::uint32_t n = 0;
    if (!in.read(reinterpret_cast<char*>(&n), sizeof(n)) || offset + 4 + n > file_size)
      throw DataError(path, "", "keys", "truncated cache");
    s.resize(n);
    if (n > 0 && !in.read(s.data(), n)) throw DataError(path, "", "keys", "truncated cache");
    offset += 4 + n;
  };
  std::string scan, viewpoint;
  for (std::uint64_t r = 0; r < h.count; ++r) {
    get_string(scan);
    get_string(viewpoint);
    store.add_key(scan, viewpoint);
  }
  offset += (8 - offset % 8) % 8;
  const std::uint64_t value_bytes = h.count * FeatureStore::kViews * h.dim * sizeof(float);
  if (offset + value_bytes != file_size)
    throw DataError(path, "", "values",
                    "cache size mismatch: expected " + std::to_string(offset + value_bytes) +
                        " bytes, file has " + std::to_string(file_size));
  in.seekg(static_cast<std::streamoff>(offset));
  store.values_.resize(value_bytes / sizeof(float));
  if (!in.read(reinterpret_cast<char*>(store.values_.data()),
               static_cast<std::streamsize>(value_bytes)))
    throw DataError(path, "", "values", "truncated cache");
  store.source_ = path;
  return store;
}

bool FeatureStore::cache_is_fresh(const std::string& tsv_path, const std::string& cache) {
  std::uint64_t size = 0;
  std::int64_t mtime = 0;
  if (!stat_file(tsv_path, size, mtime)) return false;
  std::ifstream in(cache, std::ios::binary);
  CacheHeader h{};
  if (!in || !in.read(reinterpret_cast<char*>(&h), sizeof(h))) return false;
  return std::memcmp(h.magic, kCacheMagic, sizeof(h.magic)) == 0 && h.version == kCacheVersion &&
         h.tsv_size == size && h.tsv_mtime_ns == mtime;
}

}  // namespace vln::data
