// GloVe-format word vectors picked for a word vocabulary: the rows of the vocabulary's words,
// zeros elsewhere, and errors that name the file and the line.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "vln/core/error.hpp"
#include "vln/data/word_vectors.hpp"

namespace fs = std::filesystem;
using namespace vln;

namespace {

std::string write_temp(const std::string& name, const std::string& text) {
  const auto path = fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
  std::ofstream(path) << text;
  return path.string();
}

data::WordTokenizer vocabulary() {
  return data::WordTokenizer({"<PAD>", "<UNK>", "<EOS>", "walk", "left", "stairs", "<BOS>"});
}

std::string error_of(const std::string& path) {
  try {
    data::read_word_vectors(path, vocabulary());
  } catch (const DataError& e) {
    return e.what();
  }
  return "";
}

TEST(WordVectors, KeepsTheVocabularyRowsAndZerosTheRest) {
  const auto path = write_temp("glove_ok",
                               "the 0.5 0.25 -1\nwalk 1 2 3\nleft -0.5 0 1e-3\nwalk 9 9 9\n"
                               "kitchen 7 7 7\n");
  auto v = data::read_word_vectors(path, vocabulary());
  EXPECT_EQ(v.dim, 3);
  ASSERT_EQ(v.values.size(), 7u * 3u);
  EXPECT_EQ(v.found_count, 2u);
  EXPECT_TRUE(v.found[3]);   // walk: its first vector
  EXPECT_TRUE(v.found[4]);   // left
  EXPECT_FALSE(v.found[5]);  // stairs is not in the file
  EXPECT_FALSE(v.found[0]);
  EXPECT_FLOAT_EQ(v.values[3 * 3 + 0], 1.0f);
  EXPECT_FLOAT_EQ(v.values[3 * 3 + 2], 3.0f);
  EXPECT_FLOAT_EQ(v.values[4 * 3 + 2], 1e-3f);
  EXPECT_FLOAT_EQ(v.values[5 * 3 + 1], 0.0f);
  fs::remove(path);
}

TEST(WordVectors, BadFilesAreRefusedNamingTheLine) {
  auto path = write_temp("glove_short", "walk 1 2 3\nleft 1 2\n");
  EXPECT_NE(error_of(path).find("line 2"), std::string::npos) << error_of(path);
  EXPECT_NE(error_of(path).find("expected 3 values"), std::string::npos);
  fs::remove(path);
  path = write_temp("glove_nan", "walk 1 2 3\nleft 1 nan 2\n");
  EXPECT_NE(error_of(path).find("line 2"), std::string::npos) << error_of(path);
  fs::remove(path);
  path = write_temp("glove_word", "walk 1 x 3\n");
  EXPECT_NE(error_of(path).find("\"x\""), std::string::npos) << error_of(path);
  fs::remove(path);
  path = write_temp("glove_none", "kitchen 1 2 3\n");
  EXPECT_NE(error_of(path).find("none of the vocabulary"), std::string::npos) << error_of(path);
  fs::remove(path);
  EXPECT_NE(error_of("/nonexistent/glove.txt").find("/nonexistent/glove.txt"), std::string::npos);
}

}  // namespace
