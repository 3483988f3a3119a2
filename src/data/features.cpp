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

#include "base64.hpp"
#include "cache_stamp.hpp"
#include "feature_cache.hpp"
#include "vln/core/error.hpp"
#include "vln/core/hash.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/core/progress.hpp"

namespace vln::data {

namespace {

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

std::optional<std::uint64_t> file_size(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return std::nullopt;
  return static_cast<std::uint64_t>(st.st_size);
}

/// True when no element is NaN or Inf (all exponent bits set): one branch-free pass that the
/// compiler vectorises, since it runs over every value of a first load.
bool all_finite(const float* values, std::size_t n) {
  std::uint32_t special = 0;
  for (std::size_t i = 0; i < n; ++i) {
    std::uint32_t bits;
    std::memcpy(&bits, values + i, sizeof(bits));
    special |= static_cast<std::uint32_t>((~bits & 0x7f800000u) == 0);
  }
  return special == 0;
}

/// Where a parsed row goes: false when the store already has its key.
using RowSink =
    std::function<bool(const std::string& scan, const std::string& viewpoint, const float* values)>;

/// Parses TSV rows one line at a time (so a multi-GB file never sits in memory twice) and
/// hands each row's values to a sink.
class TsvParser {
 public:
  /// `reserve_for_size` (0 = no reservation) sizes the store's value array once from the first
  /// row's length, so that a multi-GB file is not copied by the array's growth.
  TsvParser(FeatureStore& store, std::string source, RowSink sink,
            std::uint64_t reserve_for_size = 0)
      : store_(store),
        source_(std::move(source)),
        sink_(std::move(sink)),
        reserve_for_size_(reserve_for_size) {}

  void line(std::string_view text, std::size_t line_no) {
    const bool crlf = !text.empty() && text.back() == '\r';
    if (crlf) text.remove_suffix(1);
    if (text.empty()) return;  // blank lines carry no row (as Python's csv reader)
    std::array<std::string_view, 6> fields = split(text, line_no);
    const std::string scan(fields[0]), viewpoint(fields[1]);
    if (scan.empty()) fail(line_no, 1, kNames[0], "expected a non-empty scan id");
    if (viewpoint.empty()) fail(line_no, 2, kNames[1], "expected a non-empty viewpoint id");
    header(fields, crlf, line_no);
    decode(fields[5], line_no);
    if (!all_finite(floats_.data(), row_floats())) report_non_finite(line_no, scan, viewpoint);
    if (rows_ == 0) {
      first_line_ = line_no;
      if (reserve_for_size_ > 0)
        store_.reserve(static_cast<std::size_t>(reserve_for_size_ / (text.size() + 1)) * 101 / 100 +
                       1);
    }
    if (!sink_(scan, viewpoint, floats_.data()))
      fail(line_no, 2, kNames[1], "duplicate row for scan " + scan + " viewpoint " + viewpoint);
    ++rows_;
  }

  std::size_t rows() const { return rows_; }

 private:
  std::size_t row_floats() const {
    return static_cast<std::size_t>(FeatureStore::kViews) * static_cast<std::size_t>(store_.dim());
  }

  /// The six columns. The last (features, ~400 KB of a real row) is not searched for a seventh
  /// tab: the base64 decoder rejects a tab anyway, and features_problem() then names the column.
  std::array<std::string_view, 6> split(std::string_view text, std::size_t line_no) const {
    std::array<std::string_view, 6> fields;
    std::size_t col = 0, start = 0;
    for (; col < 5; ++col) {
      const void* tab = std::memchr(text.data() + start, '\t', text.size() - start);
      if (tab == nullptr) break;
      const auto at = static_cast<std::size_t>(static_cast<const char*>(tab) - text.data());
      fields[col] = text.substr(start, at - start);
      start = at + 1;
    }
    fields[col++] = text.substr(start);
    if (col != 6)
      fail(line_no, static_cast<int>(col) + 1, kNames[col],
           "expected 6 tab-separated columns (scanId, viewpointId, image_w, image_h, vfov, "
           "features), found " +
               std::to_string(col));
    return fields;
  }

  /// image_w, image_h, vfov: the first row sets them, every other row must repeat them.
  void header(const std::array<std::string_view, 6>& fields, bool crlf, std::size_t line_no) {
    int hdr[3];
    for (int c = 2; c < 5; ++c)
      if (!parse_plain_int(std::string(fields[c]), hdr[c - 2]))
        fail(line_no, c + 1, kNames[c],
             "expected a plain non-negative integer, got '" + std::string(fields[c]) + "'");
    if (rows_ == 0) {
      header_.image_w = hdr[0];
      header_.image_h = hdr[1];
      header_.vfov = hdr[2];
      header_.line_ending = crlf ? "\r\n" : "\n";  // the store gets it once D is known
      return;
    }
    const int expected[3] = {header_.image_w, header_.image_h, header_.vfov};
    for (int c = 0; c < 3; ++c)
      if (hdr[c] != expected[c])
        fail(line_no, c + 3, kNames[c + 2],
             "expected " + std::to_string(expected[c]) + " as on the first row, got " +
                 std::to_string(hdr[c]));
  }

  /// A problem with the features column, unless it holds a tab: then the row has too many.
  [[noreturn]] void fail_features(std::string_view b64, std::size_t line_no,
                                  const std::string& problem) const {
    if (std::memchr(b64.data(), '\t', b64.size()) != nullptr)
      fail(line_no, 7, "", "expected 6 tab-separated columns, found more");
    fail(line_no, 6, kNames[5], problem);
  }

  /// The features column into floats_ (the first row fixes D and creates the store).
  void decode(std::string_view b64, std::size_t line_no) {
    const std::ptrdiff_t bytes = base64::decoded_size(b64.data(), b64.size());
    if (bytes < 0)
      fail_features(b64, line_no,
                    "base64 length " + std::to_string(b64.size()) + " is not a multiple of 4");
    const std::size_t per_view = sizeof(float) * FeatureStore::kViews;
    if (store_.dim() == 0) {
      if (bytes == 0 || static_cast<std::size_t>(bytes) % per_view != 0)
        fail_features(b64, line_no,
                      "expected base64 of float32[36][D]: " + std::to_string(bytes) +
                          " bytes is not a positive multiple of 144");
      store_ = FeatureStore(static_cast<int>(static_cast<std::size_t>(bytes) / per_view));
      store_.header = header_;
      floats_.resize(row_floats() + base64::kOutputSlack / sizeof(float));
    }
    const std::size_t expected_bytes = row_floats() * sizeof(float);
    if (static_cast<std::size_t>(bytes) != expected_bytes)
      fail_features(b64, line_no,
                    "expected float32[36][" + std::to_string(store_.dim()) + "] (" +
                        std::to_string(expected_bytes) + " bytes, D from line " +
                        std::to_string(first_line_) + "), got " + std::to_string(bytes) + " bytes");
    // Straight into the row buffer, which stays in the CPU's cache for the checks and the sink.
    auto* out = reinterpret_cast<std::uint8_t*>(floats_.data());
    const std::string problem = base64::decode(b64.data(), b64.size(), out);
    if (!problem.empty()) fail_features(b64, line_no, problem);
    if (!host_is_little_endian()) {
      for (std::size_t i = 0; i < row_floats(); ++i) {
        std::uint32_t u;
        std::memcpy(&u, &floats_[i], 4);
        u = __builtin_bswap32(u);
        std::memcpy(&floats_[i], &u, 4);
      }
    }
  }

  [[noreturn]] void fail(std::size_t line_no, int column, const std::string& name,
                         const std::string& problem) const {
    std::string field = "column " + std::to_string(column);
    if (!name.empty()) field += " (" + name + ")";
    throw DataError(source_, "line " + std::to_string(line_no), field, problem);
  }

  // NaN or Inf would flow silently into every score: refuse them with the row and the element.
  [[noreturn]] void report_non_finite(std::size_t line_no, const std::string& scan,
                                      const std::string& viewpoint) const {
    std::size_t i = 0;
    while (std::isfinite(floats_[i])) ++i;
    const std::size_t dim = static_cast<std::size_t>(store_.dim());
    std::ostringstream problem;
    problem << "view " << i / dim << ", element " << i % dim << ": expected a finite float32, got "
            << floats_[i];
    throw DataError(
        source_,
        "line " + std::to_string(line_no) + " (scan " + scan + ", viewpoint " + viewpoint + ")",
        "column 6 (features)", problem.str());
  }

  static constexpr const char* kNames[7] = {"scanId", "viewpointId", "image_w", "image_h",
                                            "vfov",   "features",    ""};
  FeatureStore& store_;
  std::string source_;
  RowSink sink_;
  std::uint64_t reserve_for_size_ = 0;
  FeatureHeader header_;
  std::size_t rows_ = 0, first_line_ = 1;
  std::vector<float> floats_;  ///< one row, plus the decoder's slack
};

/// Feeds the TSV at `path` to `parser` line by line through one sliding buffer (a multi-GB file
/// never sits in memory whole, and no line is copied except the one that straddles the end of
/// a read), hashing its bytes on the way for the cache key.
std::uint64_t parse_tsv_file(const std::string& path, std::uint64_t size, TsvParser& parser) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw DataError(path, "", "", "cannot open feature TSV");
  hash::Hasher hasher;
  ProgressBar bar("features " + path, static_cast<std::int64_t>(size >> 20), "MB",
                  size > (64u << 20));
  std::vector<char> buffer(std::size_t{4} << 20);
  std::size_t held = 0, line_no = 0;  // held: the start of a line not ended yet
  std::uint64_t consumed = 0;
  for (;;) {
    if (held == buffer.size()) buffer.resize(buffer.size() * 2);  // a line longer than it
    in.read(buffer.data() + held, static_cast<std::streamsize>(buffer.size() - held));
    const auto got = static_cast<std::size_t>(in.gcount());
    if (in.bad()) throw DataError(path, "", "", "read failed");
    if (got == 0) break;
    hasher.update(buffer.data() + held, got);
    consumed += got;
    const std::size_t end = held + got;
    std::size_t pos = 0;
    while (const void* nl = std::memchr(buffer.data() + pos, '\n', end - pos)) {
      const auto at = static_cast<std::size_t>(static_cast<const char*>(nl) - buffer.data());
      parser.line(std::string_view(buffer.data() + pos, at - pos), ++line_no);
      pos = at + 1;
    }
    std::memmove(buffer.data(), buffer.data() + pos, end - pos);
    held = end - pos;
    bar.set(static_cast<std::int64_t>(consumed >> 20));
  }
  if (held > 0) parser.line(std::string_view(buffer.data(), held), ++line_no);  // no newline
  bar.finish();
  if (parser.rows() == 0) throw DataError(path, "", "", "no feature rows (empty TSV)");
  return hasher.digest();
}

/// The cache beside `tsv` if it was built from a TSV with these bytes and its checksum holds;
/// a corrupt cache is reported and left to be rebuilt, a stale one rebuilt quietly.
/// The TSV is re-hashed unless its stamp (cache_stamp.hpp) says it has not changed since it was.
std::optional<FeatureStore> read_matching_cache(const std::string& tsv, std::uint64_t tsv_size,
                                                const std::string& cache) {
  const std::optional<feature_cache::Key> h = feature_cache::read_key(cache);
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

/// Where a first load's rows go while the cache is written: each row's values are streamed to the
/// cache file as they are decoded (only its key goes to the store), and the finished file is
/// mapped as the store's values. The TSV's values thus land in memory once, in the page cache,
/// instead of on the heap and again in the page cache. A cache that cannot be written (a
/// read-only directory, a full disk) is warned about and the rows go to the heap instead.
class FeatureCacheSink {
 public:
  FeatureCacheSink(FeatureStore& store, std::string cache);
  ~FeatureCacheSink();
  RowSink sink();
  /// Write the keys, header and checksum and map the file; false (values on the heap) when the
  /// cache could not be written.
  bool finish(feature_cache::Key key);

 private:
  void open();
  void give_up(const DataError& e);

  FeatureStore& store_;
  std::string cache_;
  bool opened_ = false;
  std::unique_ptr<feature_cache::Writer> writer_;
};

std::string base64_encode(const void* data, std::size_t bytes) {
  return base64::encode(data, bytes);
}

std::vector<std::uint8_t> base64_decode(const std::string& text) {
  std::ptrdiff_t n = base64::decoded_size(text.data(), text.size());
  if (n < 0)
    throw DataError("base64", "", "",
                    "length " + std::to_string(text.size()) + " is not a multiple of 4");
  std::vector<std::uint8_t> out(static_cast<std::size_t>(n) + base64::kOutputSlack);
  std::string problem = base64::decode(text.data(), text.size(), out.data());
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

RowSink FeatureStore::heap_sink() {
  return [this](const std::string& scan, const std::string& viewpoint, const float* values) {
    if (index_.count(scan + "_" + viewpoint) != 0) return false;
    add(scan, viewpoint, values);
    return true;
  };
}

FeatureStore FeatureStore::parse_tsv(const std::string& text, const std::string& source) {
  FeatureStore store;
  TsvParser parser(store, source, store.heap_sink());
  std::size_t line_no = 0, pos = 0;
  while (pos < text.size()) {
    std::size_t nl = text.find('\n', pos);
    if (nl == std::string::npos) nl = text.size();
    parser.line(std::string_view(text).substr(pos, nl - pos), ++line_no);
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
  FeatureStore store;
  if (!use_cache) {
    TsvParser parser(store, path, store.heap_sink(), *size);
    parse_tsv_file(path, *size, parser);
  } else {
    const std::optional<cache_stamp::FileId> before = cache_stamp::identify(path);
    FeatureCacheSink sink(store, cache);
    TsvParser parser(store, path, sink.sink(), 0);
    const std::uint64_t tsv_hash = parse_tsv_file(path, *size, parser);
    if (sink.finish({*size, tsv_hash}) && before)
      cache_stamp::write(path, *before, cache, tsv_hash);
  }
  store.source_ = path;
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
  feature_cache::Writer writer(path, dim_);
  for (std::size_t r = 0; r < keys_.size(); ++r) writer.add_row(row(r));
  writer.finish(scans_, viewpoints_, header, {tsv_size, tsv_hash});
}

FeatureStore FeatureStore::read_cache(const std::string& path) {
  feature_cache::Contents contents = feature_cache::read(path);
  FeatureStore store(contents.dim);
  store.header = contents.header;
  for (std::size_t r = 0; r < contents.scans.size(); ++r) {
    const std::string& scan = contents.scans[r];
    const std::string& viewpoint = contents.viewpoints[r];
    if (store.index_.count(scan + "_" + viewpoint) != 0)
      throw DataError(path, "", "keys", "duplicate key " + scan + "_" + viewpoint);
    store.add_key(scan, viewpoint);
  }
  store.mapping_ = std::move(contents.file.pages);
  store.mapped_values_ = contents.values;
  store.source_ = path;
  return store;
}

bool FeatureStore::cache_is_fresh(const std::string& tsv_path, const std::string& cache) {
  const std::optional<std::uint64_t> size = file_size(tsv_path);
  const std::optional<feature_cache::Key> key = feature_cache::read_key(cache);
  if (!size || !key || key->tsv_size != *size) return false;
  try {
    return key->tsv_hash == hash::file_hash(tsv_path);
  } catch (const DataError&) {
    return false;
  }
}

FeatureCacheSink::FeatureCacheSink(FeatureStore& store, std::string cache)
    : store_(store), cache_(std::move(cache)) {}

FeatureCacheSink::~FeatureCacheSink() = default;

RowSink FeatureCacheSink::sink() {
  return [this](const std::string& scan, const std::string& viewpoint, const float* values) {
    if (store_.index_.count(scan + "_" + viewpoint) != 0) return false;
    if (!opened_) open();
    if (writer_) {
      try {
        writer_->add_row(values);
        store_.add_key(scan, viewpoint);
        return true;
      } catch (const DataError& e) {
        give_up(e);
      }
    }
    store_.add(scan, viewpoint, values);
    return true;
  };
}

void FeatureCacheSink::open() {
  opened_ = true;
  try {
    writer_ = std::make_unique<feature_cache::Writer>(cache_, store_.dim());
  } catch (const DataError& e) {
    VLN_WARN("feature cache not written (" << e.what() << "); the TSV will be parsed again");
  }
}

void FeatureCacheSink::give_up(const DataError& e) {
  VLN_WARN("feature cache not written (" << e.what() << "); the TSV will be parsed again");
  store_.values_ = writer_->read_back();  // the rows so far exist only in the unfinished file
  writer_.reset();
}

bool FeatureCacheSink::finish(feature_cache::Key key) {
  if (!writer_) return false;
  try {
    writer_->finish(store_.scans_, store_.viewpoints_, store_.header, key);
    feature_cache::Mapping file = writer_->map_finished();
    store_.mapping_ = std::move(file.pages);
    store_.mapped_values_ =
        reinterpret_cast<const float*>(file.data + feature_cache::kValuesOffset);
    writer_.reset();
    return true;
  } catch (const DataError& e) {
    give_up(e);
    return false;
  }
}

}  // namespace vln::data
