#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <regex>

#include "vln/core/error.hpp"
#include "vln/core/hash.hpp"
// The baseline (SSE2) build of xxHash, to compare the library's hashes with.
#define XXH_INLINE_ALL
#include <xxhash.h>

#include "vln/core/io.hpp"
#include "vln/core/json.hpp"
#include "vln/core/json_records.hpp"
#include "vln/core/memory.hpp"
#include "vln/core/progress.hpp"
#include "vln/core/revision.hpp"
#include "vln/core/rng.hpp"
#include "vln/core/thread_pool.hpp"

namespace fs = std::filesystem;

TEST(Error, DataErrorNamesFileRecordField) {
  vln::DataError e("a.json", "entry 3", "pose", "expected 16 numbers");
  EXPECT_STREQ(e.what(), "a.json: entry 3: field 'pose': expected 16 numbers");
  EXPECT_EQ(e.field(), "pose");
}

TEST(Error, CheckThrowsInternalError) {
  int n = 3;
  EXPECT_THROW(VLN_CHECK(n == 4, "n=" << n), vln::InternalError);
  EXPECT_NO_THROW(VLN_CHECK(n == 3, ""));
}

TEST(Rng, SameSeedSameSequenceDifferentSeedDiffers) {
  vln::Rng a(7), b(7), c(8);
  std::vector<std::int64_t> va, vb, vc;
  for (int i = 0; i < 16; ++i) {
    va.push_back(a.uniform_int(0, 1000));
    vb.push_back(b.uniform_int(0, 1000));
    vc.push_back(c.uniform_int(0, 1000));
  }
  EXPECT_EQ(va, vb);
  EXPECT_NE(va, vc);
}

TEST(Rng, ShuffleIsAPermutation) {
  const std::vector<int> identity{0, 1, 2, 3, 4, 5, 6, 7};
  vln::Rng r(1), again(1);
  auto v = identity, w = identity;
  r.shuffle(v);
  again.shuffle(w);
  auto sorted = v;
  std::sort(sorted.begin(), sorted.end());
  EXPECT_EQ(sorted, identity);  // every element once ...
  EXPECT_NE(v, identity);       // ... moved (an identity "shuffle" fails here) ...
  EXPECT_EQ(v, w);              // ... and the same order for the same seed
}

TEST(StableHash, KnownValue) {
  // FNV-1a 64 of "a" is a published constant.
  EXPECT_EQ(vln::stable_hash("a"), 0xaf63dc4c8601ec8cULL);
}

TEST(Hash, Xxh3KnownValueAndStreamingAgree) {
  EXPECT_EQ(vln::hash::content_hash(""), 0x2D06800538D394C2ull);  // XXH3_64 test vector
  std::string text(10000, 'x');
  for (std::size_t i = 0; i < text.size(); ++i) text[i] = static_cast<char>(i * 31 % 251);
  vln::hash::Hasher h;
  h.update(text.substr(0, 17));
  h.update(text.substr(17));
  EXPECT_EQ(h.digest(), vln::hash::content_hash(text));
  EXPECT_NE(vln::hash::content_hash(text.substr(1)), vln::hash::content_hash(text));
  EXPECT_EQ(vln::hash::to_hex(0x2D06800538D394C2ull), "2d06800538d394c2");
}

// content_hash and Hasher use the AVX2 build of XXH3 where the CPU has it: the values must be
// the baseline build's (compiled here, header-only) for short, medium and long inputs, however
// the stream is cut.
TEST(Hash, EveryBuildOfXxh3GivesTheSameValues) {
  std::string text(3u << 20, '\0');
  std::uint64_t x = 88172645463325252ull;
  for (auto& c : text) {
    x ^= x << 13, x ^= x >> 7, x ^= x << 17;
    c = static_cast<char>(x);
  }
  for (std::size_t n : std::vector<std::size_t>{0, 1, 3, 16, 17, 128, 129, 240, 241, 1024, 1025,
                                                4096, 65537, 3u << 20}) {
    const std::string_view part(text.data(), n);
    const std::uint64_t baseline = XXH3_64bits(part.data(), part.size());
    EXPECT_EQ(vln::hash::content_hash(part), baseline) << n;
    vln::hash::Hasher h;
    for (std::size_t at = 0, cut = 1; at < n; at += cut, cut = cut * 7 % 100003 + 1)
      h.update(part.substr(at, std::min(cut, n - at)));
    EXPECT_EQ(h.digest(), baseline) << n;
  }
}

TEST(Io, AtomicWriteAndRead) {
  auto dir = fs::temp_directory_path() / ("vln_core_" + std::to_string(::getpid()));
  vln::io::ensure_writable_dir(dir.string());
  auto path = (dir / "x.txt").string();
  vln::io::write_file_atomic(path, "hello\n");
  EXPECT_EQ(vln::io::read_file(path), "hello\n");
  fs::remove_all(dir);
}

namespace {
struct ScratchDir {
  std::string path = (fs::temp_directory_path() /
                      ("vln_core_" + std::to_string(::getpid()) + "_" +
                       ::testing::UnitTest::GetInstance()->current_test_info()->name()))
                         .string();
  ScratchDir() {
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~ScratchDir() { fs::remove_all(path); }
};

std::string atomic_write_error(const std::string& path) {
  try {
    vln::io::write_file_atomic(path, "new\n");
  } catch (const vln::DataError& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST(Io, AtomicWriteGoesThroughSymlinks) {
  ScratchDir d;
  fs::create_directories(d.path + "/real");
  vln::io::write_file_atomic(d.path + "/real/file.txt", "old\n");
  fs::permissions(d.path + "/real/file.txt", fs::perms::owner_read | fs::perms::owner_write);
  fs::create_symlink("real/file.txt", d.path + "/link.txt");        // relative
  fs::create_symlink(d.path + "/link.txt", d.path + "/link2.txt");  // a chain
  vln::io::write_file_atomic(d.path + "/link2.txt", "new\n");
  EXPECT_TRUE(fs::is_symlink(d.path + "/link2.txt"));
  EXPECT_TRUE(fs::is_symlink(d.path + "/link.txt"));
  EXPECT_EQ(vln::io::read_file(d.path + "/real/file.txt"), "new\n");
  EXPECT_EQ(fs::status(d.path + "/real/file.txt").permissions() & fs::perms::all,
            fs::perms::owner_read | fs::perms::owner_write);
  // A dangling link: its target is created, the link stays.
  fs::create_symlink("real/later.txt", d.path + "/dangling.txt");
  vln::io::write_file_atomic(d.path + "/dangling.txt", "x");
  EXPECT_TRUE(fs::is_symlink(d.path + "/dangling.txt"));
  EXPECT_EQ(vln::io::read_file(d.path + "/real/later.txt"), "x");
  // No temp files left anywhere.
  std::size_t entries = 0;
  for (const auto& e : fs::recursive_directory_iterator(d.path))
    entries += e.path().empty() ? 0 : 1;
  EXPECT_EQ(entries, 6u);  // real/, file.txt, later.txt, link.txt, link2.txt, dangling.txt
}

TEST(Io, AtomicWriteRefusesTargetsThatAreNotRegularFiles) {
  ScratchDir d;
  const std::string fifo = d.path + "/fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  std::string e = atomic_write_error(fifo);
  EXPECT_NE(e.find(fifo + ": exists and is not a regular file"), std::string::npos) << e;
  EXPECT_TRUE(fs::is_fifo(fifo));
  fs::create_symlink("fifo", d.path + "/to_fifo");  // through a link too
  EXPECT_NE(atomic_write_error(d.path + "/to_fifo").find("not a regular file"), std::string::npos);
  EXPECT_TRUE(fs::is_fifo(fifo));
  fs::create_directories(d.path + "/dir");
  EXPECT_NE(atomic_write_error(d.path + "/dir").find("not a regular file"), std::string::npos);
  EXPECT_TRUE(fs::is_directory(d.path + "/dir"));
  // A character device like /dev/full (made here, never the real one): as root it was replaced.
  const std::string device = d.path + "/full";
  if (::mknod(device.c_str(), S_IFCHR | 0666, makedev(1, 7)) == 0) {
    EXPECT_NE(atomic_write_error(device).find("not a regular file"), std::string::npos);
    EXPECT_TRUE(fs::is_character_file(device));
  }
  EXPECT_EQ(std::distance(fs::directory_iterator(d.path), fs::directory_iterator()),
            fs::exists(device) ? 4 : 3);  // nothing else written
}

TEST(Io, AtomicWriteRemovesStaleTempFilesOfDeadProcesses) {
  ScratchDir d;
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  ASSERT_GT(child, 0);
  ASSERT_EQ(::waitpid(child, nullptr, 0), child);  // now a PID without a process
  const std::string target = d.path + "/out.json";
  const std::string dead = target + ".tmp." + std::to_string(child);
  const std::string live = target + ".tmp." + std::to_string(::getppid());
  const std::string other = d.path + "/other.json.tmp." + std::to_string(child);
  for (const std::string& f : {dead, live, other}) std::ofstream(f) << "partial";
  vln::io::write_file_atomic(target, "{}");
  EXPECT_FALSE(fs::exists(dead));
  EXPECT_TRUE(fs::exists(live));   // its writer may still be running
  EXPECT_TRUE(fs::exists(other));  // another target's: left to its own writes
  EXPECT_EQ(vln::io::read_file(target), "{}");
  // The directory is listed once per process; the other target's leftover goes when it is
  // written.
  vln::io::write_file_atomic(d.path + "/other.json", "[]");
  EXPECT_FALSE(fs::exists(other));
  EXPECT_TRUE(fs::exists(live));
}

TEST(Io, MalformedJsonNamesLineAndColumn) {
  auto path = (fs::temp_directory_path() / ("vln_bad_" + std::to_string(::getpid()) + ".json"));
  std::ofstream(path) << "[\n  {\"a\": 1,,}\n]";
  try {
    vln::io::read_json(path.string());
    FAIL() << "expected DataError";
  } catch (const vln::DataError& e) {
    EXPECT_NE(std::string(e.what()).find("line 2"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("malformed JSON"), std::string::npos);
  }
  fs::remove(path);
}

TEST(Io, NumberOverflowNamesFileKeyAndLine) {
  auto error_of = [](const std::string& text) -> vln::DataError {
    try {
      vln::io::parse_json(text, "x.json");
    } catch (const vln::DataError& e) {
      return e;
    } catch (const std::exception& e) {
      ADD_FAILURE() << "not a DataError: " << e.what();
    }
    ADD_FAILURE() << "no error for " << text;
    return vln::DataError("", "", "", "");
  };
  vln::DataError e = error_of("{\"train\": {\"iters\": 3,\n  \"lr\": 1e999}}");
  EXPECT_EQ(e.file(), "x.json");
  EXPECT_EQ(e.field(), "train.lr");
  EXPECT_EQ(e.record(), "line 2 column 9");
  EXPECT_NE(std::string(e.what()).find("number 1e999 overflows"), std::string::npos) << e.what();
  e = error_of("[{\"path\": [\"a\"]}, {\"heading\": -2e400, \"path\": []}]");
  EXPECT_EQ(e.field(), "[1].heading");
  e = error_of("[[1, 2], [3, 1E+999]]");
  EXPECT_EQ(e.field(), "[1][1]");
  e = error_of("1e999");
  EXPECT_EQ(e.field(), "");
  EXPECT_EQ(e.record(), "line 1 column 1");
  // Big but finite numbers and huge integers (read as doubles) are fine.
  EXPECT_NO_THROW(vln::io::parse_json("[1e308, 123456789012345678901234567890]", "x.json"));
}

TEST(Io, MissingFileIsDataError) {
  EXPECT_THROW(vln::io::read_file("/nonexistent/vln/file"), vln::DataError);
}

TEST(Json, GetNamesKeyAndType) {
  auto obj = nlohmann::json::parse(R"({"scan": 5})");
  vln::json::Context ctx{"R2R_x.json", "entry 0"};
  try {
    vln::json::get<std::string>(obj, "scan", ctx, "a string");
    FAIL();
  } catch (const vln::DataError& e) {
    EXPECT_STREQ(e.what(), "R2R_x.json: entry 0: field 'scan': expected a string, got an integer");
  }
  EXPECT_THROW(vln::json::get<int>(obj, "path", ctx, "an integer"), vln::DataError);
  EXPECT_EQ(vln::json::get<int>(obj, "scan", ctx, "an integer"), 5);
}

// The fast-reader skeleton of json_records.hpp with a two-field format: {"id": str, "xs":
// [[num...]...]} records; anything the format does not take declines (the caller's checked
// reader then names the error).
namespace {
struct PairsFormat {
  std::vector<std::pair<std::string, std::vector<double>>> out;
  int field(const std::string& key) const { return key == "id" ? 0 : key == "xs" ? 1 : -1; }
  unsigned required() const { return 1u; }
  void begin_record() { out.emplace_back(); }
  bool end_record(unsigned seen) { return !(seen & 2u) || !out.back().second.empty(); }
  bool string_value(int field, int depth, const std::string& v) {
    if (field != 0 || depth != 0) return false;
    out.back().first = v;
    return true;
  }
  bool number_value(int field, int depth, double v, const std::int64_t*) {
    if (field != 1 || depth != 2) return false;
    out.back().second.push_back(v);
    return true;
  }
  bool bool_value(int, int, bool) { return false; }
  bool open_list(int field, int depth) { return field == 1 && depth <= 1; }
  bool close_list(int, int) { return true; }
};
bool accepted(const std::string& text) {
  PairsFormat format;
  return vln::json::read_records(text, format);
}
}  // namespace

TEST(JsonRecords, ReadsFlatRecordsAndDeclinesAnythingElse) {
  PairsFormat format;
  ASSERT_TRUE(vln::json::read_records(
      R"([{"id": "a", "xs": [[1, 2.5], [3]], "note": {"skipped": [1, {"x": null}]}}, {"id": "b"}])",
      format));
  ASSERT_EQ(format.out.size(), 2u);
  EXPECT_EQ(format.out[0].first, "a");
  EXPECT_EQ(format.out[0].second, (std::vector<double>{1, 2.5, 3}));
  EXPECT_EQ(format.out[1].first, "b");
  EXPECT_TRUE(accepted("[]"));
  EXPECT_FALSE(accepted(R"([{"xs": [[1]]}])"));                  // a required field missing
  EXPECT_FALSE(accepted(R"([{"id": "a", "id": "b"}])"));         // a repeated key
  EXPECT_FALSE(accepted(R"([{"id": null}])"));                   // null
  EXPECT_FALSE(accepted(R"([{"id": "a", "xs": [{"x": 1}]}])"));  // an object inside a value
  EXPECT_FALSE(accepted(R"([{"id": "a", "xs": [[[1]]]}])"));     // a list the format refuses
  EXPECT_FALSE(accepted(R"([{"id": "a", "xs": []}])"));          // the format's end_record check
  EXPECT_FALSE(accepted(R"({"id": "a"})"));                      // not a list
  EXPECT_FALSE(accepted(R"([{"id": "a"})"));                     // malformed
}

TEST(ThreadPool, CoversAllIndicesAndRethrows) {
  std::vector<int> hit(1000, 0);
  vln::parallel_for(hit.size(), 2, [&](std::size_t i) { hit[i] += 1; });
  for (int h : hit) EXPECT_EQ(h, 1);
  EXPECT_THROW(vln::parallel_for(10, 2,
                                 [](std::size_t i) {
                                   if (i == 5) throw vln::Error("boom");
                                 }),
               vln::Error);
}

TEST(Progress, FormatDuration) {
  EXPECT_EQ(vln::ProgressBar::format_duration(65), "1:05");
  EXPECT_EQ(vln::ProgressBar::format_duration(3725), "1:02:05");
}

// FileBytes maps a regular file (the same bytes read_file gives), reads what it does not map (an
// empty file) and names a missing file.
TEST(IoFileBytes, MapsFilesReadsTheRestAndNamesMissingOnes) {
  const fs::path file =
      fs::temp_directory_path() / ("vln_file_bytes_" + std::to_string(::getpid()));
  std::string text(100000, 'x');
  for (std::size_t i = 0; i < text.size(); i += 7) text[i] = static_cast<char>('a' + i % 26);
  vln::io::write_file_atomic(file.string(), text);
  {
    const vln::io::FileBytes bytes(file.string());
    EXPECT_EQ(bytes.view(), text);
  }
  const fs::path empty = file.string() + "_empty";
  vln::io::write_file_atomic(empty.string(), "");
  EXPECT_TRUE(vln::io::FileBytes(empty.string()).view().empty());
  try {
    vln::io::FileBytes missing(file.string() + "_missing");
    ADD_FAILURE() << "opened a missing file";
  } catch (const vln::DataError& e) {
    EXPECT_EQ(e.file(), file.string() + "_missing");
  }
  fs::remove(file);
  fs::remove(empty);
}

namespace {
// The smaps block of the mapping that holds `address`, or "" if none does.
std::string smaps_block_of(const void* address) {
  std::ifstream in("/proc/self/smaps");
  const auto at = reinterpret_cast<std::uintptr_t>(address);
  std::string line, block;
  bool inside = false;
  while (std::getline(in, line)) {
    std::uintptr_t lo = 0, hi = 0;
    if (std::sscanf(line.c_str(), "%lx-%lx ", &lo, &hi) == 2 && line.find(':') > 8) {
      if (inside) return block;
      inside = lo <= at && at < hi;
      block.clear();
    }
    if (inside) block += line + "\n";
  }
  return inside ? block : "";
}
}  // namespace

TEST(Memory, HeapOnHugePagesAfterPreferHugePages) {
#if defined(__SANITIZE_ADDRESS__)
  GTEST_SKIP() << "AddressSanitizer replaces malloc: the glibc heap is not where blocks live";
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
  GTEST_SKIP() << "AddressSanitizer replaces malloc: the glibc heap is not where blocks live";
#endif
#endif
  std::ifstream thp("/sys/kernel/mm/transparent_hugepage/enabled");
  std::string modes;
  std::getline(thp, modes);
  if (modes.empty() || modes.find("[never]") != std::string::npos)
    GTEST_SKIP() << "transparent huge pages are off on this kernel: " << modes;
  // In a child: the malloc settings it makes last for the process.
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    const bool advised = vln::memory::prefer_huge_pages(std::size_t{16} << 20);
    auto* block = static_cast<char*>(std::malloc(std::size_t{6} << 20));
    for (std::size_t i = 0; i < (std::size_t{6} << 20); i += 4096) block[i] = 1;
    const std::string smaps = smaps_block_of(block + (std::size_t{3} << 20));
    const auto field = smaps.find("THPeligible:");
    const bool eligible = field != std::string::npos && std::atoi(smaps.c_str() + field + 12) == 1;
    if (!eligible)
      std::fprintf(stderr, "advised %d, mapping of the block:\n%s", advised, smaps.c_str());
    std::_Exit(advised && eligible ? 0 : 1);
  }
  int status = 0;
  ASSERT_EQ(waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << "the heap block is not in a huge-page-eligible mapping";
}

// The revision is fixed when the binary is built: a 40-digit commit, "-dirty" for uncommitted
// code, or "unknown" outside git; and the same on every call (no git asked at run time).
TEST(SourceRevision, IsTheBuildsCommitAndStable) {
  const std::string revision = vln::source_revision();
  EXPECT_TRUE(std::regex_match(revision, std::regex("[0-9a-f]{40}(-dirty)?|unknown"))) << revision;
  EXPECT_EQ(vln::source_revision(), revision);
}
