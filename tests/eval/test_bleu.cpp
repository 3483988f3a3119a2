// Corpus BLEU-4 (multi-bleu.perl's rules) on hand-computed cases, a speaker's score on a split
// as eval_speaker.py computes it, and (suite BleuR2R) agreement with NLTK's corpus_bleu on the
// real val splits.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "vln/core/error.hpp"
#include "vln/core/rng.hpp"
#include "vln/data/episode.hpp"
#include "vln/data/generated_instructions.hpp"
#include "vln/data/tokenizer.hpp"
#include "vln/eval/bleu.hpp"

namespace {

using vln::eval::corpus_bleu;
using vln::eval::Sentence;

Sentence words(const std::string& text) {
  Sentence out;
  std::string word;
  for (char ch : text + " ") {
    if (ch != ' ') {
      word += ch;
    } else if (!word.empty()) {
      out.push_back(word);
      word.clear();
    }
  }
  return out;
}

TEST(Bleu, PerfectMatchIsOne) {
  auto s =
      corpus_bleu({{words("walk past the sofa and stop")}}, {words("walk past the sofa and stop")});
  EXPECT_EQ(s.bleu, 1.0);
  EXPECT_EQ(s.unpenalized_bleu, 1.0);
  EXPECT_EQ(s.brevity_penalty, 1.0);
  EXPECT_EQ(s.hypothesis_length, 6);
  EXPECT_EQ(s.reference_length, 6);
  EXPECT_EQ(s.ngrams, (std::array<std::int64_t, 4>{6, 5, 4, 3}));
}

TEST(Bleu, BrevityPenaltyUsesTheClosestReference) {
  // c = 6; references of 8 and 10 words: r = 8, BP = exp(1 - 8/6); every n-gram matches.
  auto s = corpus_bleu({{words("a b c d e f g h"), words("z y x w v u t s r q")}},
                       {words("a b c d e f")});
  EXPECT_EQ(s.reference_length, 8);
  EXPECT_DOUBLE_EQ(s.brevity_penalty, std::exp(1.0 - 8.0 / 6.0));
  EXPECT_DOUBLE_EQ(s.bleu, std::exp(-1.0 / 3.0));
  EXPECT_EQ(s.unpenalized_bleu, 1.0);
}

TEST(Bleu, EquallyCloseReferencesTieToTheShorter) {
  // c = 6, references of 4 and 8 words are both 2 away: r = 4 (not 8), so no penalty. With the
  // longer one it would be exp(1 - 8/6).
  auto s = corpus_bleu({{words("a b c d e f g h"), words("a b c d")}}, {words("a b c d e f")});
  EXPECT_EQ(s.reference_length, 4);
  EXPECT_EQ(s.brevity_penalty, 1.0);
  EXPECT_EQ(s.bleu, 1.0);
  // c = 5 between 3 and 7: r = 3; between 3 and 5 (exact): r = 5.
  EXPECT_EQ(corpus_bleu({{words("a b c d e f g"), words("a b c")}}, {words("a b c d e")})
                .reference_length,
            3);
  EXPECT_EQ(
      corpus_bleu({{words("a b c"), words("a b c d e")}}, {words("a b c d e")}).reference_length,
      5);
}

TEST(Bleu, CountsAreClippedByTheMostInOneReference) {
  auto s = corpus_bleu({{words("the cat")}}, {words("the the the the")});
  EXPECT_EQ(s.matches[0], 1);  // "the" occurs once in the reference
  EXPECT_EQ(s.ngrams[0], 4);
  EXPECT_DOUBLE_EQ(s.precisions[0], 0.25);
  EXPECT_EQ(s.matches[1], 0);
  EXPECT_EQ(s.bleu, 0.0);  // no matching bigram
  // The maximum over references, not the sum: 2 (second reference), not 3.
  s = corpus_bleu({{words("the cat"), words("the the cat")}}, {words("the the the the")});
  EXPECT_EQ(s.matches[0], 2);
  EXPECT_EQ(s.matches[1], 1);  // "the the"
}

TEST(Bleu, NoMatching4GramGivesZero) {
  // Hypothesis 4-grams "a b c d", "b c d e"; the reference has none of them.
  auto s = corpus_bleu({{words("a b c x d e")}}, {words("a b c d e")});
  EXPECT_EQ(s.matches, (std::array<std::int64_t, 4>{5, 3, 1, 0}));
  EXPECT_EQ(s.ngrams, (std::array<std::int64_t, 4>{5, 4, 3, 2}));
  EXPECT_DOUBLE_EQ(s.precisions[1], 0.75);
  EXPECT_DOUBLE_EQ(s.precisions[2], 1.0 / 3.0);
  EXPECT_EQ(s.precisions[3], 0.0);
  EXPECT_EQ(s.bleu, 0.0);
  EXPECT_EQ(s.unpenalized_bleu, 0.0);
  // multi-bleu.perl: a hypothesis shorter than 4 words has no 4-grams, so alone it scores 0.
  EXPECT_EQ(corpus_bleu({{words("a b")}}, {words("a b")}).bleu, 0.0);
  EXPECT_EQ(corpus_bleu({{words("a b")}}, {Sentence{}}).brevity_penalty, 0.0);
}

TEST(Bleu, PrecisionsArePooledOverTheCorpus) {
  // p = 9/10, 6/8, 3/6, 2/4 (the second hypothesis matches only a b, d e and its unigrams).
  auto s = corpus_bleu({{words("a b c d e")}, {words("a b c d e")}},
                       {words("a b c d e"), words("a b x d e")});
  EXPECT_DOUBLE_EQ(s.precisions[0], 0.9);
  EXPECT_DOUBLE_EQ(s.precisions[1], 0.75);
  EXPECT_DOUBLE_EQ(s.precisions[2], 0.5);
  EXPECT_DOUBLE_EQ(s.precisions[3], 0.5);
  EXPECT_NEAR(s.bleu, std::pow(0.9 * 0.75 * 0.5 * 0.5, 0.25), 1e-15);
}

std::vector<vln::data::Episode> episodes_of(const std::string& r2r_json) {
  return vln::data::expand_episodes(vln::data::parse_r2r(r2r_json, "R2R_x.json"));
}

// Path 1: 3 instructions; 2: only 2 (skipped); 3: 4 (the 4th is no reference, though the
// hypothesis equals it).
const char* kSplit = R"([
  {"path_id": 1, "scan": "s", "path": ["a", "b"], "heading": 0, "distance": 2,
   "instructions": ["Walk past the SOFA, then stop.", "Go to the sofa.", "Stop by the sofa."]},
  {"path_id": 2, "scan": "s", "path": ["a", "b"], "heading": 0, "distance": 2,
   "instructions": ["Turn left.", "Go left."]},
  {"path_id": 3, "scan": "s", "path": ["b", "a"], "heading": 0, "distance": 2,
   "instructions": ["Exit the kitchen and wait.", "Leave the kitchen.", "Go out.",
                    "leave the kitchen and stop at the door ."]}])";

TEST(Bleu, ScoresOneHypothesisPerPathAgainstTheFirstThreeInstructions) {
  const auto split = episodes_of(kSplit);
  vln::data::GeneratedInstructions generated = {
      {"1_2", words("walk past the sofa , then stop .")},
      {"2_0", words("turn left .")},
      {"3_0", words("leave the kitchen and stop at the door .")},
      {"3_1", words("leave the kitchen and stop at the door .")}};
  auto score = vln::eval::score_instructions(split, generated, "gen.json", "R2R_x.json");
  EXPECT_EQ(score.paths_scored, 2u);
  EXPECT_EQ(score.paths_skipped, 1u);
  EXPECT_EQ(score.skipped_path_ids, (std::vector<std::int64_t>{2}));
  // The same corpus by hand: the R2R tokenizer lower-cases and splits the references.
  auto expected = corpus_bleu(
      {{words("walk past the sofa , then stop ."), words("go to the sofa ."),
        words("stop by the sofa .")},
       {words("exit the kitchen and wait ."), words("leave the kitchen ."), words("go out .")}},
      {generated[0].words, generated[2].words});
  EXPECT_EQ(score.bleu.bleu, expected.bleu);
  EXPECT_EQ(score.bleu.matches, expected.matches);
  EXPECT_GT(score.bleu.bleu, 0.3);
  EXPECT_LT(score.bleu.bleu, 0.9);
  // A path of the split with no hypothesis is an error.
  generated.erase(generated.begin() + 1);
  EXPECT_THROW(vln::eval::score_instructions(split, generated, "gen.json", "R2R_x.json"),
               vln::DataError);
}

// ---- BleuR2R: against NLTK on the real val splits ----------------------------------------------

const std::string kData = VLN_SHARED_DATA;
const std::string kPython = "/usr/bin/python3";  // Debian's, with python3-nltk
const std::string kScript = std::string(VLN_SOURCE_DIR) + "/tests/eval/nltk_bleu.py";

int shell(const std::string& command, std::string* output = nullptr) {
  FILE* pipe = ::popen(command.c_str(), "r");
  std::string out;
  char buf[4096];
  while (std::size_t n = std::fread(buf, 1, sizeof(buf), pipe)) out.append(buf, n);
  const int status = ::pclose(pipe);
  if (output) *output = out;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// A speaker-like hypothesis per path, from a seeded rule: the path's 2nd instruction, tokenized,
// with about a fifth of its words dropped (never below 5 words) and some neighbours swapped.
vln::data::GeneratedInstructions noisy_hypotheses(const std::vector<vln::data::Episode>& split) {
  vln::data::GeneratedInstructions out;
  for (const auto& e : split) {
    if (e.instruction_index != 1) continue;
    vln::Rng rng(static_cast<std::uint64_t>(e.path_id) * 7919 + 17);
    Sentence tokens = vln::data::split_sentence(e.instruction);
    Sentence kept;
    for (std::size_t i = 0; i < tokens.size(); ++i)
      if (!rng.bernoulli(0.2) || kept.size() + (tokens.size() - i) <= 5) kept.push_back(tokens[i]);
    for (std::size_t i = 1; i < kept.size(); ++i)
      if (rng.bernoulli(0.1)) std::swap(kept[i - 1], kept[i]);
    out.push_back({vln::data::make_instr_id(e.path_id, 0), kept});
  }
  return out;
}

TEST(BleuR2R, MatchesNltkCorpusBleuOnValSplits) {
  const std::string r2r = kData + "/r2r";
  if (!std::filesystem::exists(r2r + "/R2R_val_unseen.json"))
    GTEST_SKIP() << "real R2R data not found under " << r2r;
  if (!std::filesystem::exists(kPython)) GTEST_SKIP() << kPython << " not found (python3-nltk)";
  if (shell(kPython + " -c 'import nltk' 2>&1") != 0)
    GTEST_SKIP() << "NLTK is not importable by " << kPython << " (apt-get install python3-nltk)";
  const auto dir =
      std::filesystem::temp_directory_path() / ("vln_bleu_nltk_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  for (const std::string split : {"val_seen", "val_unseen"}) {
    const std::string split_file = r2r + "/R2R_" + split + ".json";
    const auto episodes = vln::data::expand_episodes(vln::data::read_r2r(split_file));
    const auto generated = noisy_hypotheses(episodes);
    for (const auto& g : generated) ASSERT_GE(g.words.size(), 4u) << g.instr_id;
    const std::string generated_file = (dir / (split + "_generated.json")).string();
    vln::data::save_generated_instructions(generated_file, generated);

    const auto ours = vln::eval::score_instructions(
        episodes, vln::data::read_generated_instructions(generated_file), generated_file,
        split_file);
    std::string output;
    ASSERT_EQ(
        shell(kPython + " " + kScript + " " + split_file + " " + generated_file + " 2>&1", &output),
        0)
        << output;
    const auto nltk = nlohmann::json::parse(output);
    EXPECT_EQ(ours.paths_scored, nltk["paths_scored"].get<std::size_t>()) << split;
    EXPECT_EQ(ours.paths_skipped, nltk["paths_skipped"].get<std::size_t>()) << split;
    EXPECT_EQ(ours.bleu.hypothesis_length, nltk["hypothesis_length"].get<std::int64_t>());
    EXPECT_EQ(ours.bleu.reference_length, nltk["reference_length"].get<std::int64_t>());
    EXPECT_NEAR(ours.bleu.bleu, nltk["bleu"].get<double>(), 1e-9) << split;
    EXPECT_NEAR(ours.bleu.unpenalized_bleu, nltk["unpenalized_bleu"].get<double>(), 1e-9) << split;
    // A real test: the hypotheses are neither perfect nor hopeless, and shorter than the
    // references, so the brevity penalty is exercised.
    EXPECT_GT(ours.bleu.bleu, 0.1) << split;
    EXPECT_LT(ours.bleu.bleu, 0.9) << split;
    EXPECT_LT(ours.bleu.brevity_penalty, 1.0) << split;
    std::printf("%s: %zu paths, BLEU %.4f (NLTK %.4f), unpenalized %.4f\n", split.c_str(),
                ours.paths_scored, 100 * ours.bleu.bleu, 100 * nltk["bleu"].get<double>(),
                100 * ours.bleu.unpenalized_bleu);
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
