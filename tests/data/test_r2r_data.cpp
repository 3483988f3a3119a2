// The real R2R files (../shared/data/r2r): what they hold, and byte-identical round trips.
#include <gtest/gtest.h>

#include <filesystem>
#include <set>

#include "vln/core/io.hpp"
#include "vln/data/dataset.hpp"
#include "vln/data/episode.hpp"

namespace {

const std::string kR2R = std::string(VLN_SHARED_DATA) + "/r2r";

struct SplitFacts {
  const char* split;
  std::size_t paths, instructions, scans;
};

TEST(R2RReal, SplitSizesAndByteIdenticalRoundTrip) {
  if (!std::filesystem::exists(kR2R + "/R2R_val_unseen.json"))
    GTEST_SKIP() << "real R2R data not found at " << kR2R << " (set VLN_SHARED_DATA)";
  // Counted from the distributed files (the paper's 14,025 / 1,020 are off: 14 train paths and
  // one val_seen path carry four instructions).
  const SplitFacts facts[] = {{"train", 4675, 14039, 61},
                              {"val_seen", 340, 1021, 56},
                              {"val_unseen", 783, 2349, 11},
                              {"test", 1391, 4173, 18}};
  vln::data::Dataset ds(kR2R);
  for (const auto& f : facts) {
    std::string file = ds.split_path(f.split);
    std::string text = vln::io::read_file(file);
    auto paths = vln::data::parse_r2r(text, file);
    EXPECT_EQ(paths.size(), f.paths) << f.split;
    auto episodes = vln::data::expand_episodes(paths);
    EXPECT_EQ(episodes.size(), f.instructions) << f.split;
    std::set<std::string> scans, ids;
    for (const auto& e : episodes) {
      scans.insert(e.scan);
      ids.insert(e.instr_id);
    }
    EXPECT_EQ(scans.size(), f.scans) << f.split;
    EXPECT_EQ(ids.size(), episodes.size()) << f.split;
    EXPECT_EQ(vln::data::write_r2r(paths), text) << f.split << ": write_r2r is not byte-identical";
    bool is_test = std::string(f.split) == "test";
    for (const auto& p : paths) {
      EXPECT_EQ(p.has_distance, !is_test);
      if (is_test) EXPECT_EQ(p.path.size(), 1u);
      else EXPECT_GE(p.path.size(), 2u);
    }
  }
  auto vu = ds.load_split("val_unseen");
  EXPECT_EQ(vu[0].path_id, 4332);
  EXPECT_EQ(vu[0].scan, "8194nk5LbLH");
  EXPECT_EQ(vu[0].path.size(), 4u);
}

}  // namespace
