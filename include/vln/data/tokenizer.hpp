// Instruction tokenizers (reference digest section 2.4).
//
// Two kinds share one interface:
//  - WordTokenizer: the classic R2R word vocabulary. Sentences are split exactly as the R2R code
//    does (split on the regex `(\W+)` keeping separators, strip + lower-case each piece, drop empty
//    pieces, break punctuation-only pieces into characters unless they are all '.'); the
//    vocabulary keeps train words with count >= min_count in Counter.most_common order
//    (frequency descending, ties in first-seen order).
//  - SentencePieceTokenizer: a sentencepiece model trained on the train split's instructions
//    (deterministic: single thread, no sampling/shuffling of the input).
//
// Both use the same special ids: <PAD>=0, <UNK>=1, <EOS>=2. The start token depends on who wrote
// the vocabulary (VocabularyConvention): vln and EnvDrop append <BOS> after the words, MatterSim
// has none, Speaker-Follower feeds id 3 whatever word sits there; sentencepiece puts <BOS> at 3.
// `encode` returns token ids in natural order without specials; `encode_seq2seq` applies the
// Seq2Seq convention.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

namespace vln::data {

inline constexpr int kPadId = 0;
inline constexpr int kUnkId = 1;
inline constexpr int kEosId = 2;

/// The R2R splitter (digest 2.4): "don't" -> {"don", "'", "t"}. UTF-8 input; ASCII follows
/// Python's re/str semantics exactly, non-ASCII letters count as word characters and
/// non-ASCII punctuation (U+00A0..U+00BF, U+2000..U+206F, U+3000..U+303F) as separators.
std::vector<std::string> split_sentence(std::string_view sentence);

/// Where a word vocabulary's start token is: the code base that wrote the vocabulary file
/// decides (reference digest 2.4 and 9). The token ids are always the file's line numbers.
enum class VocabularyConvention {
  kVln,              ///< <PAD> <UNK> <EOS> words, then <BOS> (appended when the file lacks it)
  kMatterSim,        ///< <PAD> <UNK> <EOS> words: no start token (MatterSim's build_vocab)
  kSpeakerFollower,  ///< as MatterSim's file; id 3 is fed as the start token, whatever it is
  kEnvDrop,          ///< as MatterSim's file; EnvDrop's Tokenizer appends <BOS> (never in it)
};
/// "vln" | "mattersim" | "speaker_follower" | "envdrop" (the recipe's tokenizer.convention).
VocabularyConvention parse_vocabulary_convention(const std::string& name,
                                                 const std::string& source);
std::string to_string(VocabularyConvention convention);

class Tokenizer {
 public:
  virtual ~Tokenizer() = default;
  /// "word" or "sentencepiece" (the recipe's tokenizer.kind).
  virtual std::string kind() const = 0;
  /// Number of ids, specials included; every id is in [0, vocab_size()).
  virtual int vocab_size() const = 0;
  int pad_id() const { return kPadId; }
  int unk_id() const { return kUnkId; }
  int eos_id() const { return kEosId; }
  /// The start token a decoder is fed first; -1 when the vocabulary has none (MatterSim's).
  virtual int bos_id() const = 0;
  bool has_start_token() const { return bos_id() >= 0; }
  /// Token ids in reading order, no specials; unknown words -> unk_id().
  virtual std::vector<int> encode(std::string_view text) const = 0;
  /// Inverse of encode (<PAD>, <EOS> and a dedicated <BOS> are skipped); for logs and text.
  virtual std::string decode(const std::vector<int>& ids) const = 0;
  /// The tokens of `ids` as the reference code bases write a generated instruction: the word
  /// vocabulary's entry of each id, one token per id, specials included ("<UNK>" stays one
  /// token); sentencepiece: the decoded text split as R2R splits it.
  virtual std::vector<std::string> tokens(const std::vector<int>& ids) const = 0;
  /// The model file's bytes (word: the vocab text file; sentencepiece: the model proto).
  virtual std::string serialize() const = 0;
  /// Stable hash of serialize(): checkpoints record it to detect a different vocabulary.
  std::uint64_t fingerprint() const;
  /// Write serialize() atomically to `path`.
  void save(const std::string& path) const;
};

class WordTokenizer final : public Tokenizer {
 public:
  /// `vocab` lists every token by id: "<PAD>", "<UNK>", "<EOS>", words..., and the start token
  /// as `convention` places it (kVln: "<BOS>" appended at the end if absent). DataError naming
  /// `source` and the line for a duplicate or empty token, misplaced specials, or a "<BOS>" the
  /// convention's code base never writes there.
  explicit WordTokenizer(std::vector<std::string> vocab, const std::string& source = "vocab",
                         VocabularyConvention convention = VocabularyConvention::kVln);
  /// Build from training sentences: words with count >= min_count, most_common order.
  static WordTokenizer build(const std::vector<std::string>& sentences, int min_count = 5,
                             VocabularyConvention convention = VocabularyConvention::kVln);
  /// Read a vocab file (one token per line, as R2R's train_vocab.txt).
  static WordTokenizer load(const std::string& path,
                            VocabularyConvention convention = VocabularyConvention::kVln);

  std::string kind() const override { return "word"; }
  int vocab_size() const override { return static_cast<int>(vocab_.size()); }
  int bos_id() const override { return bos_id_; }
  std::vector<int> encode(std::string_view text) const override;
  std::string decode(const std::vector<int>& ids) const override;
  std::vector<std::string> tokens(const std::vector<int>& ids) const override;
  /// One token per line, '\n'-terminated: the file load() reads back with the same convention
  /// (EnvDrop's: without the <BOS> its Tokenizer appends).
  std::string serialize() const override;

  const std::vector<std::string>& vocab() const { return vocab_; }
  std::optional<int> id(const std::string& token) const;
  VocabularyConvention convention() const { return convention_; }
  /// Number of real words: the ids that are not <PAD>, <UNK>, <EOS> or a dedicated <BOS>.
  int word_count() const { return vocab_size() - 3 - (dedicated_bos_ ? 1 : 0); }

 private:
  std::vector<std::string> vocab_;
  std::unordered_map<std::string, int> index_;
  VocabularyConvention convention_ = VocabularyConvention::kVln;
  int bos_id_ = 3;
  bool dedicated_bos_ = true;  ///< the start token is "<BOS>" (not a word that also serves)
};

class SentencePieceTokenizer final : public Tokenizer {
 public:
  /// Train on `sentences` (e.g. all train-split instructions). model_type: "unigram" or "bpe".
  /// vocab_size includes the 4 specials. Deterministic for identical input. The vocabulary may
  /// come out smaller than requested on a tiny corpus (hard_vocab_limit off).
  static SentencePieceTokenizer train(const std::vector<std::string>& sentences, int vocab_size,
                                      const std::string& model_type = "unigram");
  /// Load a model file written by save(); errors name the path.
  static SentencePieceTokenizer load(const std::string& path);
  static SentencePieceTokenizer from_bytes(const std::string& model_proto,
                                           const std::string& source);

  SentencePieceTokenizer(SentencePieceTokenizer&&) noexcept;
  SentencePieceTokenizer& operator=(SentencePieceTokenizer&&) noexcept;
  ~SentencePieceTokenizer() override;

  std::string kind() const override { return "sentencepiece"; }
  int vocab_size() const override;
  int bos_id() const override { return 3; }
  std::vector<int> encode(std::string_view text) const override;
  std::string decode(const std::vector<int>& ids) const override;
  std::vector<std::string> tokens(const std::vector<int>& ids) const override;
  std::string serialize() const override;

 private:
  struct Impl;
  explicit SentencePieceTokenizer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

/// Seq2Seq convention ([MS] utils.py:encode_sentence): the words in reversed order, then EOS,
/// then plain truncation to max_length (EOS can be cut). No padding. An empty instruction
/// gives {EOS}.
std::vector<std::int64_t> encode_seq2seq(const Tokenizer& tokenizer, std::string_view text,
                                         int max_length = 80);

/// Load a tokenizer model file of the given kind ("word" | "sentencepiece"); `convention` places
/// a word vocabulary's start token.
std::unique_ptr<Tokenizer> load_tokenizer(
    const std::string& kind, const std::string& path,
    VocabularyConvention convention = VocabularyConvention::kVln);

}  // namespace vln::data
