// Feature TSV: exact decode, byte-identical write, binary cache equality/freshness, errors.
#include <gtest/gtest.h>
#include <sys/resource.h>

#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <thread>

#include "../../src/data/cache_stamp.hpp"
#include "vln/core/error.hpp"
#include "vln/core/hash.hpp"
#include "vln/core/io.hpp"
#include "vln/data/features.hpp"

namespace fs = std::filesystem;

namespace {

const std::string kFixtures = std::string(VLN_SOURCE_DIR) + "/tests/fixtures/data";

class TempDir {
 public:
  TempDir() {
    path_ = (fs::temp_directory_path() /
             ("vln_features_" + std::to_string(::getpid()) + "_" +
              ::testing::UnitTest::GetInstance()->current_test_info()->name()))
                .string();
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() { fs::remove_all(path_); }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

// The fixture was written by Python: value(row r, view v, dim d) = (r*1000 + v*10 + d)*0.25 - 3.
float expected_value(int r, int v, int d) {
  return static_cast<float>((r * 1000 + v * 10 + d) * 0.25 - 3.0);
}

std::string error_of(const std::string& text) {
  try {
    vln::data::FeatureStore::parse_tsv(text, "bad.tsv");
  } catch (const vln::DataError& e) {
    return e.what();
  }
  return "";
}

TEST(Base64, KnownVectors) {
  using vln::data::base64_encode;
  EXPECT_EQ(base64_encode("", 0), "");
  EXPECT_EQ(base64_encode("f", 1), "Zg==");
  EXPECT_EQ(base64_encode("fo", 2), "Zm8=");
  EXPECT_EQ(base64_encode("foo", 3), "Zm9v");
  EXPECT_EQ(base64_encode("foobar", 6), "Zm9vYmFy");
  auto d = vln::data::base64_decode("Zm9vYg==");
  EXPECT_EQ(std::string(d.begin(), d.end()), "foob");
  EXPECT_THROW(vln::data::base64_decode("Zm9"), vln::DataError);
  EXPECT_THROW(vln::data::base64_decode("Zm!v"), vln::DataError);
  EXPECT_THROW(vln::data::base64_decode("Z=9v"), vln::DataError);
}

TEST(FeatureStore, ParsesFixtureExactly) {
  auto store = vln::data::FeatureStore::read_tsv(kFixtures + "/features_tiny.tsv", false);
  EXPECT_EQ(store.dim(), 3);
  ASSERT_EQ(store.size(), 3u);
  EXPECT_EQ(store.keys()[2], "scanB_b0");
  EXPECT_EQ(store.header.image_w, 640);
  EXPECT_EQ(store.header.image_h, 480);
  EXPECT_EQ(store.header.vfov, 60);
  EXPECT_EQ(store.header.line_ending, "\r\n");
  const float* row = store.at("scanA", "a1");
  for (int v = 0; v < 36; ++v)
    for (int d = 0; d < 3; ++d) ASSERT_EQ(row[v * 3 + d], expected_value(1, v, d));
  EXPECT_EQ(store.find("scanA", "zz"), nullptr);
  EXPECT_THROW(store.at("scanA", "zz"), vln::DataError);
}

TEST(FeatureStore, WriteIsByteIdentical) {
  std::string text = vln::io::read_file(kFixtures + "/features_tiny.tsv");
  auto store = vln::data::FeatureStore::parse_tsv(text, "fixture");
  EXPECT_EQ(store.to_tsv(), text);
  // LF files come back as LF.
  std::string lf = text;
  for (std::size_t p; (p = lf.find('\r')) != std::string::npos;) lf.erase(p, 1);
  EXPECT_EQ(vln::data::FeatureStore::parse_tsv(lf, "lf").to_tsv(), lf);
  // Built in memory and written, then read back: identical again.
  TempDir tmp;
  vln::data::FeatureStore built(3);
  for (std::size_t r = 0; r < store.size(); ++r)
    built.add(store.scan(r), store.viewpoint(r), store.row(r));
  built.write_tsv(tmp.path() + "/f.tsv");
  EXPECT_EQ(vln::io::read_file(tmp.path() + "/f.tsv"), text);
}

TEST(FeatureStore, CacheIsUsedWhenFreshAndEqual) {
  TempDir tmp;
  std::string tsv = tmp.path() + "/f.tsv";
  fs::copy_file(kFixtures + "/features_tiny.tsv", tsv);
  std::string cache = vln::data::FeatureStore::cache_path(tsv);
  EXPECT_EQ(cache, tsv + ".cache");
  EXPECT_FALSE(fs::exists(cache));
  auto parsed = vln::data::FeatureStore::read_tsv(tsv);  // parses and writes the cache
  ASSERT_TRUE(fs::exists(cache));
  EXPECT_TRUE(vln::data::FeatureStore::cache_is_fresh(tsv, cache));
  auto cached = vln::data::FeatureStore::read_cache(cache);
  ASSERT_EQ(cached.size(), parsed.size());
  EXPECT_EQ(cached.dim(), parsed.dim());
  EXPECT_EQ(cached.keys(), parsed.keys());
  EXPECT_EQ(cached.header.line_ending, parsed.header.line_ending);
  for (std::size_t r = 0; r < parsed.size(); ++r)
    EXPECT_EQ(std::memcmp(cached.row(r), parsed.row(r), 36 * 3 * sizeof(float)), 0);
  EXPECT_EQ(cached.to_tsv(), vln::io::read_file(tsv));

  // Prove the second read comes from the cache: a cache of other values that claims this TSV
  // (its size and content hash) is what read_tsv returns.
  vln::data::FeatureStore other(3);
  std::vector<float> shifted(36 * 3);
  for (std::size_t r = 0; r < parsed.size(); ++r) {
    for (std::size_t i = 0; i < shifted.size(); ++i) shifted[i] = parsed.row(r)[i] + 1.0f;
    other.add(parsed.scan(r), parsed.viewpoint(r), shifted.data());
  }
  const std::string tsv_bytes = vln::io::read_file(tsv);
  other.write_cache(cache, tsv_bytes.size(), vln::hash::content_hash(tsv_bytes));
  auto again = vln::data::FeatureStore::read_tsv(tsv);
  EXPECT_EQ(again.row(2)[5], parsed.row(2)[5] + 1.0f);
  EXPECT_EQ(again.source(), tsv);

  // Changing the TSV's bytes makes the cache stale: the TSV is parsed again, the cache refreshed.
  vln::io::write_file_atomic(tsv, tsv_bytes + "\r\n");
  EXPECT_FALSE(vln::data::FeatureStore::cache_is_fresh(tsv, cache));
  auto fresh = vln::data::FeatureStore::read_tsv(tsv);
  EXPECT_EQ(std::memcmp(fresh.row(2), parsed.row(2), 36 * 3 * sizeof(float)), 0);
  EXPECT_TRUE(vln::data::FeatureStore::cache_is_fresh(tsv, cache));
}

TEST(FeatureStore, CacheValuesAreMemoryMapped) {
  TempDir tmp;
  const std::string tsv = tmp.path() + "/f.tsv";
  fs::copy_file(kFixtures + "/features_tiny.tsv", tsv);
  const auto parsed = vln::data::FeatureStore::read_tsv(tsv, /*use_cache=*/false);
  EXPECT_FALSE(parsed.memory_mapped());
  EXPECT_FALSE(fs::exists(vln::data::FeatureStore::cache_path(tsv)));
  // The first load streams the values into the cache it writes and maps that file.
  const auto first = vln::data::FeatureStore::read_tsv(tsv);
  ASSERT_TRUE(first.memory_mapped());
  for (std::size_t r = 0; r < parsed.size(); ++r)
    EXPECT_EQ(std::memcmp(first.row(r), parsed.row(r), 36 * 3 * sizeof(float)), 0);
  auto mapped = vln::data::FeatureStore::read_tsv(tsv);
  ASSERT_TRUE(mapped.memory_mapped());
  const auto copy = mapped;  // shares the mapping
  EXPECT_TRUE(copy.memory_mapped());
  EXPECT_EQ(copy.row(1), mapped.row(1));
  // Replacing the cache (always by rename) leaves the mapped file's values in place.
  fs::remove(vln::data::FeatureStore::cache_path(tsv));
  parsed.write_cache(vln::data::FeatureStore::cache_path(tsv));
  EXPECT_EQ(mapped.row(2)[5], expected_value(2, 1, 2));  // element 5 = view 1, dim 2
  // add() moves the values to the heap first.
  std::vector<float> extra(36 * 3, 7.0f);
  mapped.add("scanZ", "z0", extra.data());
  EXPECT_FALSE(mapped.memory_mapped());
  for (std::size_t r = 0; r < parsed.size(); ++r)
    EXPECT_EQ(std::memcmp(mapped.row(r), parsed.row(r), 36 * 3 * sizeof(float)), 0);
  EXPECT_EQ(mapped.at("scanZ", "z0")[107], 7.0f);
  EXPECT_TRUE(copy.memory_mapped());
}

namespace {
// A copy of the fixture TSV with a cache built by read_tsv, in `dir`.
std::string tsv_with_cache(const std::string& dir) {
  std::string tsv = dir + "/f.tsv";
  fs::copy_file(kFixtures + "/features_tiny.tsv", tsv);
  vln::data::FeatureStore::read_tsv(tsv);
  return tsv;
}
}  // namespace

TEST(FeatureStore, EditKeepingSizeAndMtimeIsSeen) {
  TempDir tmp;
  std::string tsv = tsv_with_cache(tmp.path());
  std::string text = vln::io::read_file(tsv);
  // Row 2's first base64 character 'w' -> 'x': the same size, another float.
  std::size_t line2 = text.find('\n') + 1;
  std::size_t b64 = text.rfind('\t', text.find('\n', line2)) + 1;
  ASSERT_NE(text[b64], 'x');
  text[b64] = 'x';
  auto stamp = fs::last_write_time(tsv);
  {
    std::fstream f(tsv, std::ios::in | std::ios::out | std::ios::binary);
    f.write(text.data(), static_cast<std::streamsize>(text.size()));
  }
  fs::last_write_time(tsv, stamp);
  ASSERT_EQ(fs::file_size(tsv), text.size());
  auto edited = vln::data::FeatureStore::parse_tsv(text, "edited");
  auto read = vln::data::FeatureStore::read_tsv(tsv);
  ASSERT_NE(edited.row(1)[0], expected_value(1, 0, 0));
  EXPECT_EQ(read.row(1)[0], edited.row(1)[0]);
  EXPECT_EQ(std::memcmp(read.row(1), edited.row(1), 36 * 3 * sizeof(float)), 0);
}

// The stamp lets a cached load skip re-hashing the TSV; it is written only for a TSV whose
// time stamps are older than the racy window, and any write to the TSV (even one that keeps its
// size and restores its mtime) changes its ctime, so the stamp stops matching.
TEST(FeatureStore, StampSkipsTheRehashOnlyWhileTheTsvIsUnchanged) {
  namespace stamp = vln::data::cache_stamp;
  TempDir tmp;
  const std::string tsv = tmp.path() + "/f.tsv";
  fs::copy_file(kFixtures + "/features_tiny.tsv", tsv);
  const std::string cache = vln::data::FeatureStore::cache_path(tsv);
  vln::data::FeatureStore::read_tsv(tsv);
  ASSERT_TRUE(fs::exists(cache));
  EXPECT_FALSE(fs::exists(stamp::stamp_path(cache))) << "stamp written for a just-written TSV";

  std::this_thread::sleep_for(std::chrono::duration<double>(stamp::kRacySeconds + 0.2));
  const std::uint64_t hash = vln::hash::file_hash(tsv);
  EXPECT_FALSE(stamp::matches(tsv, cache, hash));
  EXPECT_TRUE(vln::data::FeatureStore::read_tsv(tsv).memory_mapped());  // hashed, then stamped
  EXPECT_TRUE(stamp::matches(tsv, cache, hash));
  EXPECT_FALSE(stamp::matches(tsv, cache, hash + 1));
  EXPECT_TRUE(vln::data::FeatureStore::read_tsv(tsv).memory_mapped());  // by the stamp

  std::string text = vln::io::read_file(tsv);
  const std::size_t b64 = text.rfind('\t', text.find('\n')) + 1;
  text[b64] = text[b64] == 'A' ? 'B' : 'A';
  const auto mtime = fs::last_write_time(tsv);
  {
    std::fstream f(tsv, std::ios::in | std::ios::out | std::ios::binary);
    f.write(text.data(), static_cast<std::streamsize>(text.size()));
  }
  fs::last_write_time(tsv, mtime);
  EXPECT_FALSE(stamp::matches(tsv, cache, hash)) << "an in-place edit kept the stamp";
  const auto edited = vln::data::FeatureStore::parse_tsv(text, "edited");
  const auto read = vln::data::FeatureStore::read_tsv(tsv);
  EXPECT_EQ(std::memcmp(read.row(0), edited.row(0), 36 * 3 * sizeof(float)), 0);
  EXPECT_FALSE(stamp::matches(tsv, cache, vln::hash::file_hash(tsv))) << "racy TSV stamped";

  // A rewritten cache (another inode and mtime) does not match the old stamp either.
  std::this_thread::sleep_for(std::chrono::duration<double>(stamp::kRacySeconds + 0.2));
  vln::data::FeatureStore::read_tsv(tsv);
  ASSERT_TRUE(stamp::matches(tsv, cache, vln::hash::file_hash(tsv)));
  vln::io::write_file_atomic(cache, vln::io::read_file(cache));
  EXPECT_FALSE(stamp::matches(tsv, cache, vln::hash::file_hash(tsv)));
}

TEST(FeatureStore, FlippedCacheByteIsDetectedAndRebuilt) {
  TempDir tmp;
  std::string tsv = tsv_with_cache(tmp.path());
  std::string cache = vln::data::FeatureStore::cache_path(tsv);
  const std::string good = vln::io::read_file(cache);
  // Flip a bit in the first float (the block starts at byte 64), in the last key (before the
  // 8-byte checksum) and in the header's padding.
  for (std::size_t at : {std::size_t{64}, good.size() - 9, std::size_t{60}}) {
    std::string bad = good;
    bad[at] ^= 0x01;
    vln::io::write_file_atomic(cache, bad);
    try {
      vln::data::FeatureStore::read_cache(cache);
      ADD_FAILURE() << "flipped byte " << at << " not detected";
    } catch (const vln::DataError& e) {
      EXPECT_NE(std::string(e.what()).find("checksum"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(cache), std::string::npos) << e.what();
    }
    auto store = vln::data::FeatureStore::read_tsv(tsv);  // warns, parses the TSV
    EXPECT_EQ(store.row(2)[36 * 3 - 1], expected_value(2, 35, 2));
    EXPECT_EQ(vln::io::read_file(cache), good) << "cache not rebuilt";
  }
  // The TSV gone: a DataError naming it, never the cache's contents.
  fs::remove(tsv);
  try {
    vln::data::FeatureStore::read_tsv(tsv);
    FAIL() << "expected DataError";
  } catch (const vln::DataError& e) {
    EXPECT_NE(std::string(e.what()).find(tsv), std::string::npos) << e.what();
  }
}

TEST(FeatureStore, CopiedDatasetReusesItsCacheUnchanged) {
  TempDir tmp;
  fs::create_directories(tmp.path() + "/a/features");
  std::string tsv = tsv_with_cache(tmp.path() + "/a/features");
  const std::string cache_bytes = vln::io::read_file(tsv + ".cache");
  std::this_thread::sleep_for(std::chrono::milliseconds(20));  // copies get newer time stamps
  fs::copy(tmp.path() + "/a", tmp.path() + "/b", fs::copy_options::recursive);
  std::string copied = tmp.path() + "/b/features/f.tsv";
  ASSERT_NE(fs::last_write_time(copied), fs::last_write_time(tsv));
  auto stamp = fs::last_write_time(copied + ".cache");
  EXPECT_TRUE(vln::data::FeatureStore::cache_is_fresh(copied, copied + ".cache"));
  auto store = vln::data::FeatureStore::read_tsv(copied);
  EXPECT_EQ(store.size(), 3u);
  EXPECT_EQ(vln::io::read_file(copied + ".cache"), cache_bytes);
  EXPECT_EQ(fs::last_write_time(copied + ".cache"), stamp) << "cache was rewritten";
  // And the cache written beside the TSV by write_tsv_and_cache is the same bytes.
  store.write_tsv_and_cache(tmp.path() + "/c.tsv");
  EXPECT_EQ(vln::io::read_file(tmp.path() + "/c.tsv.cache"), cache_bytes);
}

// A cache that cannot be finished (here: the file size limit, as a full disk would) must not
// cost the load its values, which until then existed only in the unfinished file.
TEST(FeatureStore, FirstLoadKeepsItsValuesWhenTheCacheWriteFails) {
  TempDir tmp;
  const std::string tsv = tmp.path() + "/f.tsv";
  fs::copy_file(kFixtures + "/features_tiny.tsv", tsv);
  const auto expected = vln::data::FeatureStore::read_tsv(tsv, /*use_cache=*/false);
  ASSERT_EQ(expected.size(), 3u);
  // The 64-byte header and one row of 36 x 3 floats fit, the second row does not.
  const rlim_t limit = 64 + 36 * 3 * sizeof(float) + 100;
  struct rlimit saved {};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &saved), 0);
  struct rlimit small = saved;
  small.rlim_cur = limit;
  auto* previous = std::signal(SIGXFSZ, SIG_IGN);  // EFBIG instead of the signal
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &small), 0);
  vln::data::FeatureStore store;
  std::string error;
  try {
    store = vln::data::FeatureStore::read_tsv(tsv);
  } catch (const std::exception& e) {
    error = e.what();
  }
  ::setrlimit(RLIMIT_FSIZE, &saved);
  std::signal(SIGXFSZ, previous);
  ASSERT_EQ(error, "");
  EXPECT_FALSE(store.memory_mapped());
  ASSERT_EQ(store.keys(), expected.keys());
  for (std::size_t r = 0; r < expected.size(); ++r)
    EXPECT_EQ(std::memcmp(store.row(r), expected.row(r), 36 * 3 * sizeof(float)), 0) << r;
  std::vector<std::string> left;
  for (const auto& entry : fs::directory_iterator(tmp.path()))
    left.push_back(entry.path().filename().string());
  EXPECT_EQ(left, std::vector<std::string>{"f.tsv"}) << "a cache or its temporary file was left";
  // Without the limit the next load writes the cache and maps it.
  EXPECT_TRUE(vln::data::FeatureStore::read_tsv(tsv).memory_mapped());
}

// A bad row found while the cache is being streamed: the error names the file and line, and
// neither a cache nor its temporary file is left behind.
TEST(FeatureStore, BadRowDuringAFirstLoadLeavesNoCache) {
  TempDir tmp;
  const std::string tsv = tmp.path() + "/f.tsv";
  std::string text = vln::io::read_file(kFixtures + "/features_tiny.tsv");
  const std::size_t second = text.find('\n') + 1;
  text.insert(text.find('\t', text.find('\t', second) + 1) + 1, "x");  // image_w "x640"
  vln::io::write_file_atomic(tsv, text);
  try {
    vln::data::FeatureStore::read_tsv(tsv);
    FAIL() << "expected DataError";
  } catch (const vln::DataError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(tsv), std::string::npos) << what;
    EXPECT_NE(what.find("line 2"), std::string::npos) << what;
    EXPECT_NE(what.find("image_w"), std::string::npos) << what;
  }
  std::vector<std::string> left;
  for (const auto& entry : fs::directory_iterator(tmp.path()))
    left.push_back(entry.path().filename().string());
  EXPECT_EQ(left, std::vector<std::string>{"f.tsv"});
}

TEST(FeatureStore, BadCacheIsRejected) {
  TempDir tmp;
  vln::io::write_file_atomic(tmp.path() + "/x.cache", "not a cache at all, definitely not");
  try {
    vln::data::FeatureStore::read_cache(tmp.path() + "/x.cache");
    FAIL() << "expected DataError";
  } catch (const vln::DataError& e) {
    EXPECT_NE(std::string(e.what()).find("bad magic"), std::string::npos) << e.what();
  }
}

TEST(FeatureStore, ErrorsNameLineAndColumn) {
  std::string text = vln::io::read_file(kFixtures + "/features_tiny.tsv");
  std::size_t line2 = text.find('\n') + 1;
  std::size_t b64_2 = text.rfind('\t', text.find('\n', line2)) + 1;

  std::string bad = text;
  bad[b64_2 + 10] = '*';
  std::string e = error_of(bad);
  EXPECT_NE(e.find("bad.tsv"), std::string::npos) << e;
  EXPECT_NE(e.find("line 2"), std::string::npos) << e;
  EXPECT_NE(e.find("column 6 (features)"), std::string::npos) << e;
  EXPECT_NE(e.find("invalid base64 character '*' at offset 10"), std::string::npos) << e;

  // Row 3 with D = 2 while row 1 set D = 3.
  std::size_t line3 = text.find('\n', line2) + 1;
  std::vector<float> two(72, 1.0f);
  std::string short_row =
      "scanB\tb9\t640\t480\t60\t" + vln::data::base64_encode(two.data(), two.size() * 4) + "\r\n";
  e = error_of(text.substr(0, line3) + short_row);
  EXPECT_NE(e.find("line 3"), std::string::npos) << e;
  EXPECT_NE(e.find("float32[36][3]"), std::string::npos) << e;
  EXPECT_NE(e.find("got 288 bytes"), std::string::npos) << e;

  e = error_of("scanA\ta0\t640\t480\r\n");
  EXPECT_NE(e.find("line 1"), std::string::npos) << e;
  EXPECT_NE(e.find("expected 6 tab-separated columns"), std::string::npos) << e;

  e = error_of(text.substr(0, line2) + "scanA\ta1\t640\t48x\t60\tAAAA\r\n");
  EXPECT_NE(e.find("line 2"), std::string::npos) << e;
  EXPECT_NE(e.find("column 4 (image_h)"), std::string::npos) << e;

  e = error_of(text.substr(0, line2) + text.substr(0, line2));
  EXPECT_NE(e.find("duplicate row"), std::string::npos) << e;

  e = error_of("scanA\ta0\t640\t480\t60\tAAAA\r\n");
  EXPECT_NE(e.find("not a positive multiple of 144"), std::string::npos) << e;

  e = error_of("");
  EXPECT_NE(e.find("empty"), std::string::npos) << e;
}

}  // namespace

TEST(FeatureStore, NonFiniteValuesNameFileRowAndElement) {
  std::string text = vln::io::read_file(kFixtures + "/features_tiny.tsv");
  auto store = vln::data::FeatureStore::parse_tsv(text, "fixture");
  const float bad_values[] = {std::numeric_limits<float>::quiet_NaN(),
                              std::numeric_limits<float>::infinity(),
                              -std::numeric_limits<float>::infinity()};
  for (float bad : bad_values) {
    vln::data::FeatureStore edited(3);
    for (std::size_t r = 0; r < store.size(); ++r) {
      std::vector<float> row(store.row(r), store.row(r) + 36 * 3);
      if (r == 1) row[3 * 3 + 1] = bad;  // view 3, element 1 of the second row
      edited.add(store.scan(r), store.viewpoint(r), row.data());
    }
    std::string e = error_of(edited.to_tsv());
    EXPECT_NE(e.find("bad.tsv: line 2 (scan scanA, viewpoint a1): field 'column 6 (features)'"),
              std::string::npos)
        << e;
    EXPECT_NE(e.find("view 3, element 1: expected a finite float32"), std::string::npos) << e;
  }
}
