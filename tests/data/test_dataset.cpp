// Dataset directories: split look-up (flat and r2r/), connectivity resolution, feature files.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "vln/core/error.hpp"
#include "vln/data/dataset.hpp"

namespace fs = std::filesystem;

namespace {

const std::string kFixtures = std::string(VLN_SOURCE_DIR) + "/tests/fixtures/data";

struct TempTree {
  std::string root =
      (fs::temp_directory_path() / ("vln_dataset_" + std::to_string(::getpid()))).string();
  TempTree() {
    fs::remove_all(root);
    fs::create_directories(root + "/world/connectivity");
    fs::create_directories(root + "/world/features");
    fs::create_directories(root + "/real/r2r");
    fs::create_directories(root + "/real/connectivity");
    fs::copy_file(kFixtures + "/R2R_tiny.json", root + "/world/R2R_val_seen.json");
    fs::copy_file(kFixtures + "/R2R_tiny_test.json", root + "/world/R2R_test.json");
    fs::copy_file(kFixtures + "/R2R_tiny.json", root + "/real/r2r/R2R_val_unseen.json");
    fs::copy_file(kFixtures + "/features_tiny.tsv", root + "/world/features/resnet.tsv");
    std::ofstream(root + "/world/features/notes.txt") << "x";
  }
  ~TempTree() { fs::remove_all(root); }
};

TEST(Dataset, FlatLayout) {
  TempTree t;
  vln::data::Dataset ds(t.root + "/world/");
  EXPECT_EQ(ds.dir(), t.root + "/world");
  EXPECT_EQ(ds.connectivity_dir(), t.root + "/world/connectivity");
  EXPECT_EQ(ds.splits(), (std::vector<std::string>{"test", "val_seen"}));
  EXPECT_TRUE(ds.has_split("val_seen"));
  EXPECT_FALSE(ds.has_split("train"));
  EXPECT_EQ(ds.split_path("val_seen"), t.root + "/world/R2R_val_seen.json");
  EXPECT_EQ(ds.load_episodes("val_seen").size(), 10u);
  EXPECT_EQ(ds.feature_files(), (std::vector<std::string>{t.root + "/world/features/resnet.tsv"}));
  EXPECT_EQ(ds.feature_file("resnet"), t.root + "/world/features/resnet.tsv");
  try {
    ds.feature_file("clip");
    FAIL();
  } catch (const vln::DataError& e) {
    EXPECT_NE(std::string(e.what()).find("present: resnet"), std::string::npos) << e.what();
  }
  try {
    ds.split_path("train");
    FAIL();
  } catch (const vln::DataError& e) {
    std::string msg = e.what();
    EXPECT_NE(msg.find("R2R_train.json"), std::string::npos) << msg;
    EXPECT_NE(msg.find("splits present: test, val_seen"), std::string::npos) << msg;
  }
}

TEST(Dataset, RealLayoutWithR2RFolderAndSiblingConnectivity) {
  TempTree t;
  vln::data::Dataset root(t.root + "/real");  // <dir>/r2r/R2R_*.json, <dir>/connectivity
  EXPECT_EQ(root.split_path("val_unseen"), t.root + "/real/r2r/R2R_val_unseen.json");
  EXPECT_EQ(root.connectivity_dir(), t.root + "/real/connectivity");
  vln::data::Dataset r2r(t.root + "/real/r2r");  // --data ../shared/data/r2r
  EXPECT_EQ(r2r.split_path("val_unseen"), t.root + "/real/r2r/R2R_val_unseen.json");
  EXPECT_EQ(r2r.connectivity_dir(), t.root + "/real/connectivity");
  vln::data::Dataset explicit_conn(t.root + "/real/r2r", "/somewhere/else");
  EXPECT_EQ(explicit_conn.connectivity_dir(), "/somewhere/else");
  EXPECT_TRUE(r2r.feature_files().empty());
}

TEST(Dataset, MissingDirectoryIsADataError) {
  EXPECT_THROW(vln::data::Dataset("/nonexistent/vln/dataset"), vln::DataError);
}

}  // namespace

// A scan an R2R entry names without a graph is the entry's fault: the error names the R2R file,
// the entry and field 'scan' (it used to blame scans.txt, or a simulator call in training).
TEST(Dataset, EntryWithUnknownScanIsBlamedOnTheR2RFile) {
  TempTree t;
  const std::string conn = t.root + "/world/connectivity";
  const std::string split = t.root + "/world/R2R_val_seen.json";
  auto error_of = [&]() -> vln::DataError {
    try {
      vln::data::Dataset(t.root + "/world").load_episodes("val_seen");
    } catch (const vln::DataError& e) {
      return e;
    }
    ADD_FAILURE() << "no DataError";
    return vln::DataError("", "", "", "");
  };
  std::ofstream(conn + "/scans.txt") << "scanA\n";
  std::ofstream(conn + "/scanA_connectivity.json") << "[]";
  vln::DataError e = error_of();
  EXPECT_EQ(e.file(), split);
  EXPECT_EQ(e.record(), "entry 2 (path_id 2)");
  EXPECT_EQ(e.field(), "scan");
  EXPECT_NE(std::string(e.what()).find("scan 'scanB' is not in " + conn + "/scans.txt"),
            std::string::npos)
      << e.what();

  std::ofstream(conn + "/scans.txt") << "scanA\nscanB\n";
  e = error_of();
  EXPECT_EQ(e.file(), split);
  EXPECT_EQ(e.record(), "entry 2 (path_id 2)");
  EXPECT_EQ(e.field(), "scan");
  EXPECT_NE(std::string(e.what()).find("has no connectivity file (" + conn +
                                       "/scanB_connectivity.json is missing)"),
            std::string::npos)
      << e.what();

  std::ofstream(conn + "/scanB_connectivity.json") << "[]";
  EXPECT_EQ(vln::data::Dataset(t.root + "/world").load_episodes("val_seen").size(), 10u);
}
