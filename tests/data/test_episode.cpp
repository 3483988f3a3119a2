// R2R episodes: byte-identical round trip, instr_id expansion, errors naming file/entry/field.
#include <gtest/gtest.h>

#include <string>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/data/episode.hpp"
#include "vln/data/pyjson.hpp"

namespace {

const std::string kFixtures = std::string(VLN_SOURCE_DIR) + "/tests/fixtures/data";

std::string error_of(const std::string& text) {
  try {
    vln::data::parse_r2r(text, "bad.json");
  } catch (const vln::DataError& e) {
    return e.what();
  }
  return "";
}

TEST(PyJson, FloatReprMatchesPython) {
  using vln::data::pyjson::format_float;
  // Expected strings are Python 3's repr() / json.dumps of the same doubles.
  EXPECT_EQ(format_float(10.86), "10.86");
  EXPECT_EQ(format_float(4.055), "4.055");
  EXPECT_EQ(format_float(0.1), "0.1");
  EXPECT_EQ(format_float(1e-05), "1e-05");
  EXPECT_EQ(format_float(1e16), "1e+16");
  EXPECT_EQ(format_float(1234567890123456.0), "1234567890123456.0");
  EXPECT_EQ(format_float(123.0), "123.0");
  EXPECT_EQ(format_float(-2.5), "-2.5");
  EXPECT_EQ(format_float(5e-324), "5e-324");
  EXPECT_EQ(format_float(1.7976931348623157e308), "1.7976931348623157e+308");
  EXPECT_EQ(format_float(0.0001), "0.0001");
  EXPECT_EQ(format_float(3.0), "3.0");
  EXPECT_EQ(format_float(0.00012345), "0.00012345");
  EXPECT_EQ(format_float(1.5e-07), "1.5e-07");
  EXPECT_EQ(format_float(2.5e+20), "2.5e+20");
  EXPECT_EQ(format_float(100.0), "100.0");
  EXPECT_EQ(format_float(1e22), "1e+22");
  EXPECT_EQ(format_float(-0.0), "-0.0");
  EXPECT_EQ(format_float(0.0), "0.0");
}

TEST(PyJson, StringEscapesAsciiOnly) {
  std::string out;
  vln::data::pyjson::append_string(out, "caf\xc3\xa9 \"q\" \\ \t\n\x01 \xf0\x9f\x98\x80");
  EXPECT_EQ(out, "\"caf\\u00e9 \\\"q\\\" \\\\ \\t\\n\\u0001 \\ud83d\\ude00\"");
}

TEST(R2R, ReadsFixture) {
  auto paths = vln::data::read_r2r(kFixtures + "/R2R_tiny.json");
  ASSERT_EQ(paths.size(), 3u);
  EXPECT_EQ(paths[0].path_id, 4332);
  EXPECT_EQ(paths[0].scan, "scanA");
  EXPECT_EQ(paths[0].path, (std::vector<std::string>{"a0", "a1", "a2", "a3"}));
  EXPECT_DOUBLE_EQ(paths[0].heading, 4.055);
  EXPECT_DOUBLE_EQ(paths[0].distance, 10.86);
  EXPECT_EQ(paths[0].instructions[1], "Go \"straight\" past the caf\xc3\xa9\t then stop.\n");
  EXPECT_EQ(paths[1].instructions.size(), 4u);
  EXPECT_DOUBLE_EQ(paths[2].heading, -1.5707963267948966);
}

TEST(R2R, RoundTripIsByteIdentical) {
  for (const char* name : {"R2R_tiny.json", "R2R_tiny_test.json"}) {
    std::string text = vln::io::read_file(kFixtures + "/" + name);
    auto paths = vln::data::parse_r2r(text, name);
    EXPECT_EQ(vln::data::write_r2r(paths), text) << name;
  }
}

TEST(R2R, TestSplitHasNoDistance) {
  auto paths = vln::data::read_r2r(kFixtures + "/R2R_tiny_test.json");
  ASSERT_EQ(paths.size(), 1u);
  EXPECT_FALSE(paths[0].has_distance);
  EXPECT_EQ(paths[0].path.size(), 1u);
}

TEST(R2R, ExpandsOneEpisodePerInstruction) {
  auto episodes = vln::data::expand_episodes(vln::data::read_r2r(kFixtures + "/R2R_tiny.json"));
  ASSERT_EQ(episodes.size(), 10u);
  EXPECT_EQ(episodes[0].instr_id, "4332_0");
  EXPECT_EQ(episodes[2].instr_id, "4332_2");
  EXPECT_EQ(episodes[3].instr_id, "17_0");
  EXPECT_EQ(episodes[6].instr_id, "17_3");
  EXPECT_EQ(episodes[6].instruction, "A fourth instruction.");
  EXPECT_EQ(episodes[6].instruction_index, 3);
  EXPECT_EQ(episodes[9].instr_id, "2_2");
  EXPECT_EQ(episodes[9].scan, "scanB");
  EXPECT_EQ(episodes[9].path.back(), "b2");
  EXPECT_EQ(vln::data::split_file("data/x", "val_seen"), "data/x/R2R_val_seen.json");
}

TEST(R2R, ErrorsNameFileEntryAndField) {
  const std::string good =
      R"({"distance": 1.0, "scan": "s", "path_id": 5, "path": ["a", "b"], "heading": 0.5, )"
      R"("instructions": ["go"]})";
  EXPECT_EQ(error_of("[" + good + "]"), "");
  std::string e = error_of("[" + good + R"(, {"scan": "s", "path_id": 7, "path": ["a"], )"
                                         R"("instructions": ["go"]}])");
  EXPECT_NE(e.find("bad.json"), std::string::npos) << e;
  EXPECT_NE(e.find("entry 1 (path_id 7)"), std::string::npos) << e;
  EXPECT_NE(e.find("heading"), std::string::npos) << e;
  EXPECT_NE(e.find("missing"), std::string::npos) << e;

  e = error_of(R"([{"scan": "s", "path_id": 3, "path": ["a", 4], "heading": 0, "instructions": []}])");
  EXPECT_NE(e.find("entry 0 (path_id 3)"), std::string::npos) << e;
  EXPECT_NE(e.find("path[1]"), std::string::npos) << e;
  EXPECT_NE(e.find("expected a string"), std::string::npos) << e;

  e = error_of(R"([{"scan": "s", "path_id": "3", "path": ["a"], "heading": 0, "instructions": []}])");
  EXPECT_NE(e.find("entry 0"), std::string::npos) << e;
  EXPECT_NE(e.find("path_id"), std::string::npos) << e;
  EXPECT_NE(e.find("integer"), std::string::npos) << e;

  e = error_of("[" + good + "," + good + "]");
  EXPECT_NE(e.find("entry 1 (path_id 5)"), std::string::npos) << e;
  EXPECT_NE(e.find("duplicate"), std::string::npos) << e;

  e = error_of(R"([{"scan": "s", "path_id": 3, "path": [], "heading": 0, "instructions": []}])");
  EXPECT_NE(e.find("non-empty"), std::string::npos) << e;

  e = error_of(R"([{"scan": "s", "path_id": 3, "path": ["a"], "heading": "north", "instructions": []}])");
  EXPECT_NE(e.find("heading"), std::string::npos) << e;
  EXPECT_NE(e.find("a string"), std::string::npos) << e;

  e = error_of("{\"a\": 1}");
  EXPECT_NE(e.find("expected a list"), std::string::npos) << e;

  e = error_of("[\n  {\"scan\": \"s\",\n   oops}\n]");
  EXPECT_NE(e.find("line 3 column 4"), std::string::npos) << e;
  EXPECT_NE(e.find("malformed JSON"), std::string::npos) << e;

  EXPECT_THROW(vln::data::read_r2r(kFixtures + "/does_not_exist.json"), vln::DataError);
}

}  // namespace
