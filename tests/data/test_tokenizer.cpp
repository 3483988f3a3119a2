// Tokenizers: the R2R splitter (digest 2.4), the word vocabulary, the Seq2Seq encoding and the
// sentencepiece model.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "vln/core/error.hpp"
#include "vln/data/episode.hpp"
#include "vln/data/tokenizer.hpp"

namespace fs = std::filesystem;
using vln::data::split_sentence;
using Tokens = std::vector<std::string>;

TEST(SplitSentence, DigestExampleDont) {
  EXPECT_EQ(split_sentence("don't"), (Tokens{"don", "'", "t"}));
}

TEST(SplitSentence, PunctuationLowerCaseAndDots) {
  EXPECT_EQ(split_sentence("  Walk down the stairs, turn LEFT.. Go!? "),
            (Tokens{"walk", "down", "the", "stairs", ",", "turn", "left", "..", "go", "!", "?"}));
  // A separator run with inner whitespace is not "punctuation only" (space is not in
  // string.punctuation), so Python keeps it as one token.
  EXPECT_EQ(split_sentence("then , ' wait"), (Tokens{"then", ", '", "wait"}));
  EXPECT_EQ(split_sentence("room_2 is 3rd"), (Tokens{"room_2", "is", "3rd"}));
  EXPECT_EQ(split_sentence("Stop."), (Tokens{"stop", "."}));
  EXPECT_TRUE(split_sentence("   ").empty());
  EXPECT_TRUE(split_sentence("").empty());
}

TEST(WordTokenizer, MostCommonOrderTiesFirstSeenAndMinCount) {
  std::vector<std::string> sentences = {"b a b a c", "a b c d", "c b a d"};
  // counts: b 4, a 4, c 3, d 2; ties keep first-seen order (b before a)
  auto tok = vln::data::WordTokenizer::build(sentences, 3);
  EXPECT_EQ(tok.vocab(), (Tokens{"<PAD>", "<UNK>", "<EOS>", "b", "a", "c", "<BOS>"}));
  EXPECT_EQ(tok.bos_id(), 6);
  EXPECT_EQ(tok.encode("A d c"), (std::vector<int>{4, 1, 5}));
  EXPECT_EQ(tok.decode({4, 1, 5, 2, 0}), "a <UNK> c");
}

TEST(WordTokenizer, Seq2SeqEncodingReversedEosTruncated) {
  auto tok = vln::data::WordTokenizer::build({"go left go left now"}, 1);
  // go=3 left=4 now=5
  EXPECT_EQ(vln::data::encode_seq2seq(tok, "go left now"), (std::vector<std::int64_t>{5, 4, 3, 2}));
  EXPECT_EQ(vln::data::encode_seq2seq(tok, ""), (std::vector<std::int64_t>{2}));
  // Plain truncation: the EOS is cut when the sentence is too long.
  EXPECT_EQ(vln::data::encode_seq2seq(tok, "go left now", 2), (std::vector<std::int64_t>{5, 4}));
}

TEST(WordTokenizer, SaveLoadRoundTripAndErrors) {
  auto tok = vln::data::WordTokenizer::build({"x y z x"}, 1);
  auto path = (fs::temp_directory_path() / "vln_test_vocab.txt").string();
  tok.save(path);
  auto loaded = vln::data::WordTokenizer::load(path);
  EXPECT_EQ(loaded.vocab(), tok.vocab());
  EXPECT_EQ(loaded.fingerprint(), tok.fingerprint());
  {
    std::ofstream bad(path);
    bad << "<PAD>\n<UNK>\n<EOS>\nx\nx\n";
  }
  try {
    vln::data::WordTokenizer::load(path);
    FAIL() << "duplicate accepted";
  } catch (const vln::DataError& e) {
    EXPECT_EQ(e.file(), path);
    EXPECT_EQ(e.record(), "line 5");
  }
  fs::remove(path);
}

// ---- The reference code bases' vocabularies (digest 2.4, 9): ids are the file's lines --------
namespace {
using vln::data::VocabularyConvention;
const Tokens kMatterSimFile = {"<PAD>", "<UNK>", "<EOS>", "the", "walk", "left"};

std::string write_vocab(const Tokens& lines) {
  auto path = (fs::temp_directory_path() / "vln_test_reference_vocab.txt").string();
  std::ofstream out(path);
  for (const auto& l : lines) out << l << "\n";
  return path;
}

// The DataError's record of loading `lines` under `convention`, or "" when it loads.
std::string refusal(const Tokens& lines, VocabularyConvention convention) {
  try {
    vln::data::WordTokenizer::load(write_vocab(lines), convention);
    return "";
  } catch (const vln::DataError& e) {
    return e.record();
  }
}
}  // namespace

TEST(ReferenceVocabulary, MatterSimHasNoStartTokenAndKeepsTheFileIds) {
  auto tok =
      vln::data::WordTokenizer::load(write_vocab(kMatterSimFile), VocabularyConvention::kMatterSim);
  EXPECT_EQ(tok.vocab_size(), 6);  // the file's lines, nothing appended
  EXPECT_FALSE(tok.has_start_token());
  EXPECT_EQ(tok.bos_id(), -1);
  EXPECT_EQ(vln::data::encode_seq2seq(tok, "walk the left"),
            (std::vector<std::int64_t>{5, 3, 4, 2}));
  EXPECT_EQ(tok.serialize(), "<PAD>\n<UNK>\n<EOS>\nthe\nwalk\nleft\n");
  // A <BOS> anywhere: not a file MatterSim's build_vocab wrote (ids would be shifted).
  EXPECT_EQ(refusal({"<PAD>", "<UNK>", "<EOS>", "<BOS>", "the"}, VocabularyConvention::kMatterSim),
            "line 4");
  EXPECT_EQ(refusal({"<PAD>", "<UNK>", "<EOS>", "the", "<BOS>"}, VocabularyConvention::kMatterSim),
            "line 5");
}

TEST(ReferenceVocabulary, SpeakerFollowerFeedsIdThreeWhateverWordItIs) {
  auto tok = vln::data::WordTokenizer::load(write_vocab(kMatterSimFile),
                                            VocabularyConvention::kSpeakerFollower);
  EXPECT_EQ(tok.vocab_size(), 6);
  EXPECT_EQ(tok.bos_id(), 3);                 // "the": SF's vocab_bos_idx
  EXPECT_EQ(tok.decode({3, 4}), "the walk");  // a word, not a special to skip
  EXPECT_EQ(tok.tokens({3, 1, 4}), (Tokens{"the", "<UNK>", "walk"}));
  // SF's own build_vocab writes <BOS> at index 3; anywhere else the file is not SF's.
  auto own = vln::data::WordTokenizer::load(write_vocab({"<PAD>", "<UNK>", "<EOS>", "<BOS>", "x"}),
                                            VocabularyConvention::kSpeakerFollower);
  EXPECT_EQ(own.bos_id(), 3);
  EXPECT_EQ(
      refusal({"<PAD>", "<UNK>", "<EOS>", "x", "<BOS>"}, VocabularyConvention::kSpeakerFollower),
      "line 5");
}

TEST(ReferenceVocabulary, EnvDropAppendsStartTokenAndSavesTheFileItRead) {
  const auto path = write_vocab(kMatterSimFile);
  auto tok = vln::data::WordTokenizer::load(path, VocabularyConvention::kEnvDrop);
  EXPECT_EQ(tok.vocab_size(), 7);  // len(vocab) + 1
  EXPECT_EQ(tok.bos_id(), 6);
  EXPECT_EQ(tok.serialize(), "<PAD>\n<UNK>\n<EOS>\nthe\nwalk\nleft\n");  // reloads the same
  tok.save(path);
  EXPECT_EQ(vln::data::WordTokenizer::load(path, VocabularyConvention::kEnvDrop).vocab(),
            tok.vocab());
  EXPECT_EQ(refusal({"<PAD>", "<UNK>", "<EOS>", "the", "<BOS>"}, VocabularyConvention::kEnvDrop),
            "line 5");
}

TEST(ReferenceVocabulary, SpecialsMustSitWhereEveryCodeBasePutsThem) {
  for (auto convention : {VocabularyConvention::kVln, VocabularyConvention::kMatterSim,
                          VocabularyConvention::kSpeakerFollower, VocabularyConvention::kEnvDrop}) {
    EXPECT_EQ(refusal({"<UNK>", "<PAD>", "<EOS>", "the"}, convention), "line 1");
    EXPECT_EQ(refusal({"<PAD>", "<UNK>", "the", "<EOS>"}, convention), "line 3");
    EXPECT_EQ(refusal({"<PAD>", "<UNK>", "<EOS>", "the", "", "walk"}, convention), "line 5");
  }
  EXPECT_EQ(vln::data::parse_vocabulary_convention("mattersim", "r"),
            VocabularyConvention::kMatterSim);
  EXPECT_THROW(vln::data::parse_vocabulary_convention("r2r", "r"), vln::DataError);
}

TEST(WordTokenizer, TokensKeepSpecialsAndPunctuationOnePerId) {
  const vln::data::WordTokenizer tok({"<PAD>", "<UNK>", "<EOS>", "walk", ",", "."});
  const int comma = 4, dot = 5;
  // Joining and re-splitting would merge ", ," into one token and break "<UNK>" into three.
  EXPECT_EQ(tok.tokens({comma, comma, dot, 1}), (Tokens{",", ",", ".", "<UNK>"}));
  EXPECT_EQ(tok.tokens({tok.bos_id(), 0}), (Tokens{"<BOS>", "<PAD>"}));
}

TEST(SentencePiece, TrainDeterministicRoundTrip) {
  std::vector<std::string> sentences;
  const char* templates[] = {"walk past the %s and turn left", "go into the %s and stop",
                             "exit the %s , turn right at the %s", "wait near the %s"};
  const char* rooms[] = {"kitchen", "bedroom", "bathroom", "hallway", "office", "dining room"};
  for (int rep = 0; rep < 5; ++rep)
    for (auto* t : templates)
      for (auto* r : rooms) {
        char buf[200];
        std::snprintf(buf, sizeof buf, t, r, r);
        sentences.emplace_back(buf);
      }
  auto a = vln::data::SentencePieceTokenizer::train(sentences, 60);
  auto b = vln::data::SentencePieceTokenizer::train(sentences, 60);
  EXPECT_EQ(a.serialize(), b.serialize()) << "training is not deterministic";
  EXPECT_LE(a.vocab_size(), 60);
  EXPECT_GT(a.vocab_size(), 10);
  auto ids = a.encode("Walk past the kitchen and turn left");
  ASSERT_FALSE(ids.empty());
  for (int id : ids) {
    EXPECT_GT(id, 3);
    EXPECT_LT(id, a.vocab_size());
  }
  EXPECT_EQ(a.decode(ids), "walk past the kitchen and turn left");
  auto path = (fs::temp_directory_path() / "vln_test_sp.model").string();
  a.save(path);
  auto loaded = vln::data::load_tokenizer("sentencepiece", path);
  EXPECT_EQ(loaded->encode("go into the office and stop"), a.encode("go into the office and stop"));
  EXPECT_EQ(loaded->fingerprint(), a.fingerprint());
  fs::remove(path);
  EXPECT_THROW(vln::data::load_tokenizer("bytes", path), vln::DataError);
}

// Real R2R: the train vocabulary vs the shipped train_vocab.txt (991 lines = 988 words + 3
// specials). Python's build_vocab on this R2R_train.json (14,039 instructions) gives 987 words;
// we must match that count and its first entries exactly.
TEST(WordTokenizerR2R, TrainVocabularyMatchesReferenceCount) {
  std::string file = std::string(VLN_SHARED_DATA) + "/r2r/R2R_train.json";
  if (!fs::exists(file)) GTEST_SKIP() << "real R2R data not found at " << file;
  auto paths = vln::data::read_r2r(file);
  std::vector<std::string> sentences;
  for (const auto& p : paths)
    for (const auto& s : p.instructions) sentences.push_back(s);
  EXPECT_EQ(sentences.size(), 14039u);
  auto tok = vln::data::WordTokenizer::build(sentences, 5);
  EXPECT_EQ(tok.word_count(), 987);
  EXPECT_EQ(tok.vocab_size(), 991);  // 3 specials + 987 words + <BOS>
  const Tokens first = {"<PAD>", "<UNK>", "<EOS>", "the", ".",  "and", "walk",
                        "turn",  "left",  "right", "to",  "go", "of"};
  EXPECT_EQ(Tokens(tok.vocab().begin(), tok.vocab().begin() + 13), first);
  EXPECT_EQ(tok.vocab()[989], "body");
  EXPECT_EQ(tok.vocab()[990], "<BOS>");
}
