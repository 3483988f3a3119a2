// Generated-instructions files (a speaker's output): parsing with errors naming the file, the
// instr_id and the field; the one-hypothesis-per-path checks against a split; the writers.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "vln/core/error.hpp"
#include "vln/data/episode.hpp"
#include "vln/data/generated_instructions.hpp"

namespace {

using vln::data::GeneratedInstructions;
using vln::data::SplitPath;

struct Failure {
  std::string record, field, message;
};

Failure parse_failure(const std::string& text) {
  try {
    vln::data::parse_generated_instructions(text, "gen.json");
  } catch (const vln::DataError& e) {
    EXPECT_EQ(e.file(), "gen.json");
    return {e.record(), e.field(), e.what()};
  }
  ADD_FAILURE() << "no error for " << text;
  return {};
}

// Split of three paths: 10 with 3 instructions, 11 with 1, 12 an augmentation path (none).
const std::vector<SplitPath> kPaths = {{10, 3}, {11, 1}, {12, 0}};

Failure check_failure(const GeneratedInstructions& generated) {
  try {
    vln::data::hypotheses_per_path(generated, kPaths, "gen.json", "R2R_x.json");
  } catch (const vln::DataError& e) {
    EXPECT_EQ(e.file(), "gen.json");
    return {e.record(), e.field(), e.what()};
  }
  ADD_FAILURE() << "no error";
  return {};
}

TEST(GeneratedInstructions, ParsesWordsAndIgnoresOtherKeys) {
  auto g = vln::data::parse_generated_instructions(
      R"({"3_1": {"words": ["walk", "past", "the", "sofa"], "score": -4.5}, "10_0": {"words": []}})",
      "gen.json");
  ASSERT_EQ(g.size(), 2u);
  EXPECT_EQ(g[0].instr_id, "10_0");  // sorted by instr_id as a string
  EXPECT_TRUE(g[0].words.empty());
  EXPECT_EQ(g[1].instr_id, "3_1");
  EXPECT_EQ(g[1].words, (std::vector<std::string>{"walk", "past", "the", "sofa"}));
}

TEST(GeneratedInstructions, ParseErrorsNameInstrIdAndField) {
  Failure f = parse_failure(R"([{"1_0": {"words": []}}])");
  EXPECT_NE(f.message.find("expected a JSON object"), std::string::npos) << f.message;
  EXPECT_NE(f.message.find("an array"), std::string::npos) << f.message;
  f = parse_failure(R"({"1_0": ["walk"]})");
  EXPECT_EQ(f.record, "instr_id 1_0");
  EXPECT_NE(f.message.find("expected an object"), std::string::npos) << f.message;
  f = parse_failure(R"({"1_0": {"words": ["a"]}, "2_0": {"text": "walk"}})");
  EXPECT_EQ(f.record, "instr_id 2_0");
  EXPECT_EQ(f.field, "words");
  EXPECT_NE(f.message.find("missing"), std::string::npos) << f.message;
  f = parse_failure(R"({"1_0": {"words": "walk past"}})");
  EXPECT_EQ(f.field, "words");
  EXPECT_NE(f.message.find("a list of strings, got a string"), std::string::npos) << f.message;
  f = parse_failure(R"({"1_0": {"words": ["walk", 3]}})");
  EXPECT_EQ(f.record, "instr_id 1_0");
  EXPECT_EQ(f.field, "words[1]");
  EXPECT_NE(f.message.find("expected a string, got an integer"), std::string::npos) << f.message;
  f = parse_failure(R"({"1_0": {"words": ["walk"]})");
  EXPECT_NE(f.message.find("malformed JSON"), std::string::npos) << f.message;
}

TEST(GeneratedInstructions, WriterMatchesPythonJsonDumpAndRoundTrips) {
  GeneratedInstructions g = {{"7_0", {"walk", "past", "\"caf\xc3\xa9\""}}, {"2_2", {}}};
  const std::string text = vln::data::write_generated_instructions(g);
  // Python: json.dumps({"7_0": {"words": ["walk", "past", '"café"']}, "2_2": {"words": []}})
  EXPECT_EQ(text, R"({"7_0": {"words": ["walk", "past", "\"caf\u00e9\""]}, "2_2": {"words": []}})");
  auto back = vln::data::parse_generated_instructions(text, "gen.json");
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[0].instr_id, "2_2");
  EXPECT_EQ(back[1].words, g[0].words);
  GeneratedInstructions duplicate = {{"1_0", {"a"}}, {"1_0", {"b"}}};
  EXPECT_THROW(vln::data::write_generated_instructions(duplicate), vln::InternalError);
}

TEST(GeneratedInstructions, OneHypothesisPerPathInSplitOrder) {
  // Path 10 under two of its instr_ids with the same words; 12 (no instructions) as "12_0".
  GeneratedInstructions g = {
      {"12_0", {"c"}}, {"10_2", {"a", "b"}}, {"11_0", {"x"}}, {"10_0", {"a", "b"}}};
  auto h = vln::data::hypotheses_per_path(g, kPaths, "gen.json", "R2R_x.json");
  ASSERT_EQ(h.size(), 3u);
  EXPECT_EQ(h[0], (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(h[1], (std::vector<std::string>{"x"}));
  EXPECT_EQ(h[2], (std::vector<std::string>{"c"}));
}

TEST(GeneratedInstructions, InstrIdsOutsideTheSplitAndMissingPathsAreErrors) {
  const GeneratedInstructions complete = {{"10_0", {"a"}}, {"11_0", {"b"}}, {"12_0", {"c"}}};
  auto with = [&](const vln::data::GeneratedInstruction& extra) {
    GeneratedInstructions g = complete;
    g.push_back(extra);
    return g;
  };
  Failure f = check_failure(with({"99_0", {"a"}}));
  EXPECT_EQ(f.record, "instr_id 99_0");
  EXPECT_NE(f.message.find("path_id 99 is not a path of R2R_x.json"), std::string::npos)
      << f.message;
  f = check_failure(with({"11_1", {"b"}}));  // path 11 has one instruction
  EXPECT_EQ(f.record, "instr_id 11_1");
  EXPECT_NE(f.message.find("not an instr_id of R2R_x.json"), std::string::npos) << f.message;
  f = check_failure(with({"12_1", {"c"}}));  // an augmentation path has only "12_0"
  EXPECT_EQ(f.record, "instr_id 12_1");
  for (const char* bad : {"walk", "10", "10_x", "10_01", "_0", "10_-1", "1 0_0"}) {
    f = check_failure(with({bad, {"a"}}));
    EXPECT_EQ(f.record, std::string("instr_id ") + bad);
    EXPECT_NE(f.message.find("expected an instr_id \"<path_id>_<k>\""), std::string::npos)
        << f.message;
  }
  f = check_failure(with({"10_1", {"other", "words"}}));
  EXPECT_EQ(f.record, "instr_id 10_1");
  EXPECT_EQ(f.field, "words");
  EXPECT_NE(f.message.find("differ from those of instr_id 10_0"), std::string::npos) << f.message;
  f = check_failure({{"10_0", {"a"}}, {"12_0", {"c"}}});
  EXPECT_EQ(f.record, "path_id 11");
  EXPECT_NE(f.message.find("no generated instruction for this path of R2R_x.json"),
            std::string::npos)
      << f.message;
}

TEST(GeneratedInstructions, SplitPathsFromEpisodesAndR2R) {
  auto paths = vln::data::parse_r2r(
      R"([{"path_id": 5, "scan": "s", "path": ["a", "b"], "heading": 0.5, "distance": 2.5,
           "instructions": ["one", "two"]},
          {"path_id": 3, "scan": "s", "path": ["b", "a"], "heading": 1, "instructions": []}])",
      "R2R_x.json");
  auto from_r2r = vln::data::split_paths(paths);
  ASSERT_EQ(from_r2r.size(), 2u);
  EXPECT_EQ(from_r2r[0].path_id, 5);
  EXPECT_EQ(from_r2r[0].instructions, 2);
  EXPECT_EQ(from_r2r[1].instructions, 0);
  auto from_episodes = vln::data::split_paths(vln::data::expand_episodes(paths));
  ASSERT_EQ(from_episodes.size(), 1u);  // a path without instructions has no episode
  EXPECT_EQ(from_episodes[0].path_id, 5);
  EXPECT_EQ(from_episodes[0].instructions, 2);
}

TEST(GeneratedInstructions, R2RFormatCopiesThePathsWithOneInstruction) {
  auto split = vln::data::parse_r2r(
      R"([{"path_id": 5, "scan": "s", "path": ["a", "b"], "heading": 0.5, "distance": 2.5,
           "instructions": ["one", "two", "three"]},
          {"path_id": 3, "scan": "t", "path": ["b", "c"], "heading": 1.25, "distance": 4.0,
           "instructions": []}])",
      "R2R_x.json");
  GeneratedInstructions g = {{"5_1", {"walk", "to", "b", "."}}, {"3_0", {"stop"}}};
  auto out = vln::data::with_generated_instructions(split, g, "gen.json", "R2R_x.json");
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0].path_id, 5);
  EXPECT_EQ(out[0].scan, "s");
  EXPECT_EQ(out[0].path, split[0].path);
  EXPECT_EQ(out[0].heading, 0.5);
  EXPECT_EQ(out[0].distance, 2.5);
  EXPECT_EQ(out[0].instructions, (std::vector<std::string>{"walk to b ."}));
  EXPECT_EQ(out[1].instructions, (std::vector<std::string>{"stop"}));
  const auto back = vln::data::parse_r2r(vln::data::write_r2r(out), "out.json");
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[1].scan, "t");
  EXPECT_EQ(back[1].distance, 4.0);
  EXPECT_EQ(back[1].instructions, out[1].instructions);
  g.pop_back();
  EXPECT_THROW(vln::data::with_generated_instructions(split, g, "gen.json", "R2R_x.json"),
               vln::DataError);
}

}  // namespace
