#include "vln/data/tokenizer.hpp"

#include <dlfcn.h>

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <cstring>
#include <sstream>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/rng.hpp"

// AddressSanitizer, as gcc (__SANITIZE_ADDRESS__) and clang (__has_feature) announce it.
#if defined(__SANITIZE_ADDRESS__)
#define VLN_UNDER_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define VLN_UNDER_ASAN 1
#endif
#endif

namespace vln::data {
namespace {

// ---- UTF-8 code points --------------------------------------------------------------------
struct CodePoint {
  std::uint32_t value;
  std::size_t begin, end;  // byte range in the source
};

std::vector<CodePoint> decode_utf8(std::string_view s) {
  std::vector<CodePoint> out;
  std::size_t i = 0;
  while (i < s.size()) {
    auto c = static_cast<unsigned char>(s[i]);
    std::size_t len = c < 0x80           ? 1
                      : (c >> 5) == 0x6  ? 2
                      : (c >> 4) == 0xE  ? 3
                      : (c >> 3) == 0x1E ? 4
                                         : 1;
    if (i + len > s.size()) len = 1;  // truncated sequence: treat the byte on its own
    std::uint32_t value = len == 1 ? c : (c & (0xFF >> (len + 1)));
    for (std::size_t k = 1; k < len; ++k)
      value = (value << 6) | (static_cast<unsigned char>(s[i + k]) & 0x3F);
    out.push_back({value, i, i + len});
    i += len;
  }
  return out;
}

// Python's \w: [A-Za-z0-9_] plus Unicode letters/digits; we approximate the non-ASCII part by
// excluding the common punctuation/symbol blocks.
bool is_word_char(std::uint32_t cp) {
  if (cp < 0x80) return std::isalnum(static_cast<int>(cp)) != 0 || cp == '_';
  if (cp >= 0xA0 && cp <= 0xBF) return false;
  if (cp == 0xD7 || cp == 0xF7) return false;
  if (cp >= 0x2000 && cp <= 0x206F) return false;
  if (cp >= 0x3000 && cp <= 0x303F) return false;
  return true;
}

// Python's str.isspace() for the characters that can occur here.
bool is_space(std::uint32_t cp) {
  return cp == ' ' || (cp >= 0x09 && cp <= 0x0D) || (cp >= 0x1C && cp <= 0x1F) || cp == 0x85 ||
         cp == 0xA0 || cp == 0x1680 || (cp >= 0x2000 && cp <= 0x200A) || cp == 0x2028 ||
         cp == 0x2029 || cp == 0x202F || cp == 0x205F || cp == 0x3000;
}

bool is_ascii_punctuation(char c) {
  return std::strchr("!\"#$%&'()*+,-./:;<=>?@[\\]^_`{|}~", c) != nullptr && c != '\0';
}

std::string strip_lower(std::string_view piece) {
  auto cps = decode_utf8(piece);
  std::size_t first = 0, last = cps.size();
  while (first < last && is_space(cps[first].value)) ++first;
  while (last > first && is_space(cps[last - 1].value)) --last;
  if (first == last) return {};
  std::string out(piece.substr(cps[first].begin, cps[last - 1].end - cps[first].begin));
  for (char& c : out)
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  return out;
}

}  // namespace

std::vector<std::string> split_sentence(std::string_view sentence) {
  // re.split(r'(\W+)', s.strip()) keeping separators == maximal runs of word / non-word chars.
  std::string stripped = strip_lower(sentence);
  auto cps = decode_utf8(stripped);
  std::vector<std::string> tokens;
  std::size_t i = 0;
  while (i < cps.size()) {
    bool word = is_word_char(cps[i].value);
    std::size_t j = i;
    while (j < cps.size() && is_word_char(cps[j].value) == word) ++j;
    std::string piece =
        strip_lower(std::string_view(stripped).substr(cps[i].begin, cps[j - 1].end - cps[i].begin));
    i = j;
    if (piece.empty()) continue;
    bool all_punct = std::all_of(piece.begin(), piece.end(), is_ascii_punctuation);
    bool all_dots = std::all_of(piece.begin(), piece.end(), [](char c) { return c == '.'; });
    if (all_punct && !all_dots) {
      for (char c : piece) tokens.emplace_back(1, c);
    } else {
      tokens.push_back(std::move(piece));
    }
  }
  return tokens;
}

std::uint64_t Tokenizer::fingerprint() const {
  return stable_hash(serialize());
}

void Tokenizer::save(const std::string& path) const {
  io::write_file_atomic(path, serialize());
}

// ---- WordTokenizer ------------------------------------------------------------------------
VocabularyConvention parse_vocabulary_convention(const std::string& name,
                                                 const std::string& source) {
  if (name == "vln") return VocabularyConvention::kVln;
  if (name == "mattersim") return VocabularyConvention::kMatterSim;
  if (name == "speaker_follower") return VocabularyConvention::kSpeakerFollower;
  if (name == "envdrop") return VocabularyConvention::kEnvDrop;
  throw DataError(
      source, "", "tokenizer.convention",
      "expected \"vln\", \"mattersim\", \"speaker_follower\" or \"envdrop\", got \"" + name + "\"");
}

std::string to_string(VocabularyConvention convention) {
  switch (convention) {
    case VocabularyConvention::kVln: return "vln";
    case VocabularyConvention::kMatterSim: return "mattersim";
    case VocabularyConvention::kSpeakerFollower: return "speaker_follower";
    case VocabularyConvention::kEnvDrop: return "envdrop";
  }
  return "?";
}

namespace {
constexpr int kSpeakerFollowerStartId = 3;  // [SF] utils.py vocab_bos_idx

// Where the start token goes, and which "<BOS>" a code base's vocabulary file can hold: a file
// that breaks its code base's rule was written by something else, and its ids would be another
// model's (the word ids shifted).
void place_start_token(std::vector<std::string>& vocab, VocabularyConvention convention,
                       const std::string& source) {
  const auto bos = std::find(vocab.begin(), vocab.end(), "<BOS>");
  const auto line = "line " + std::to_string(bos - vocab.begin() + 1);
  switch (convention) {
    case VocabularyConvention::kVln:
      if (bos == vocab.end()) vocab.push_back("<BOS>");
      return;
    case VocabularyConvention::kEnvDrop:
      if (bos != vocab.end())
        throw DataError(source, line, "<BOS>",
                        "EnvDrop's Tokenizer appends <BOS> to its vocabulary itself (it asserts "
                        "the file has none): this file was not EnvDrop's");
      vocab.push_back("<BOS>");
      return;
    case VocabularyConvention::kMatterSim:
      if (bos != vocab.end())
        throw DataError(source, line, "<BOS>",
                        "MatterSim's build_vocab writes no <BOS>: this file was not MatterSim's "
                        "(a vln or EnvDrop vocabulary?)");
      return;
    case VocabularyConvention::kSpeakerFollower:
      if (bos != vocab.end() && bos - vocab.begin() != kSpeakerFollowerStartId)
        throw DataError(source, line, "<BOS>",
                        "Speaker-Follower's vocabularies hold <BOS> at line 4 (its build_vocab) "
                        "or not at all (MatterSim's train_vocab.txt): this file was not its");
      if (vocab.size() <= static_cast<std::size_t>(kSpeakerFollowerStartId))
        throw DataError(source, "", "",
                        "Speaker-Follower feeds id 3 as the start token: the vocabulary needs "
                        "at least 4 entries");
      return;
  }
}
}  // namespace

WordTokenizer::WordTokenizer(std::vector<std::string> vocab, const std::string& source,
                             VocabularyConvention convention)
    : vocab_(std::move(vocab)), convention_(convention) {
  const char* specials[] = {"<PAD>", "<UNK>", "<EOS>"};
  for (int k = 0; k < 3; ++k) {
    if (static_cast<int>(vocab_.size()) <= k || vocab_[static_cast<std::size_t>(k)] != specials[k])
      throw DataError(source, "line " + std::to_string(k + 1), "",
                      std::string("expected the special token ") + specials[k]);
  }
  place_start_token(vocab_, convention, source);
  for (std::size_t i = 0; i < vocab_.size(); ++i) {
    if (vocab_[i].empty())
      throw DataError(source, "line " + std::to_string(i + 1), "", "empty token");
    if (!index_.emplace(vocab_[i], static_cast<int>(i)).second)
      throw DataError(source, "line " + std::to_string(i + 1), "",
                      "duplicate token '" + vocab_[i] + "'");
  }
  const auto bos = index_.find("<BOS>");
  dedicated_bos_ = bos != index_.end();
  if (convention == VocabularyConvention::kSpeakerFollower)
    bos_id_ = kSpeakerFollowerStartId;
  else
    bos_id_ = dedicated_bos_ ? bos->second : -1;
}

WordTokenizer WordTokenizer::build(const std::vector<std::string>& sentences, int min_count,
                                   VocabularyConvention convention) {
  std::unordered_map<std::string, std::size_t> slot;  // word -> position in first-seen order
  std::vector<std::pair<std::string, std::int64_t>> counts;
  for (const auto& sentence : sentences) {
    for (auto& token : split_sentence(sentence)) {
      auto [it, inserted] = slot.emplace(token, counts.size());
      if (inserted) counts.emplace_back(std::move(token), 0);
      ++counts[it->second].second;
    }
  }
  // Counter.most_common: a stable sort by count, descending, over first-seen order.
  std::stable_sort(counts.begin(), counts.end(),
                   [](const auto& a, const auto& b) { return a.second > b.second; });
  std::vector<std::string> vocab = {"<PAD>", "<UNK>", "<EOS>"};
  for (auto& [word, count] : counts) {
    if (count < min_count) break;
    vocab.push_back(word);
  }
  return WordTokenizer(std::move(vocab), "built vocabulary", convention);
}

WordTokenizer WordTokenizer::load(const std::string& path, VocabularyConvention convention) {
  std::istringstream in(io::read_file(path));
  std::vector<std::string> vocab;
  std::string line;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    vocab.push_back(line);
  }
  return WordTokenizer(std::move(vocab), path, convention);
}

std::optional<int> WordTokenizer::id(const std::string& token) const {
  auto it = index_.find(token);
  if (it == index_.end()) return std::nullopt;
  return it->second;
}

std::vector<int> WordTokenizer::encode(std::string_view text) const {
  std::vector<int> ids;
  for (const auto& token : split_sentence(text)) {
    auto it = index_.find(token);
    ids.push_back(it == index_.end() ? kUnkId : it->second);
  }
  return ids;
}

std::string WordTokenizer::decode(const std::vector<int>& ids) const {
  std::string out;
  for (int id : ids) {
    if (id == kPadId || id == kEosId || id < 0 || id >= vocab_size()) continue;
    if (dedicated_bos_ && id == bos_id_) continue;
    if (!out.empty()) out += ' ';
    out += vocab_[static_cast<std::size_t>(id)];
  }
  return out;
}

std::vector<std::string> WordTokenizer::tokens(const std::vector<int>& ids) const {
  std::vector<std::string> out;
  out.reserve(ids.size());
  for (int id : ids) {
    VLN_CHECK(id >= 0 && id < vocab_size(), "token id " << id << " outside the vocabulary");
    out.push_back(vocab_[static_cast<std::size_t>(id)]);
  }
  return out;
}

// EnvDrop's file without the <BOS> its Tokenizer appends, so that load() rebuilds the same ids.
std::string WordTokenizer::serialize() const {
  const auto end = vocab_.end() - (convention_ == VocabularyConvention::kEnvDrop ? 1 : 0);
  std::string out;
  for (auto it = vocab_.begin(); it != end; ++it) out += *it + "\n";
  return out;
}

// ---- SentencePieceTokenizer ---------------------------------------------------------------
// sentencepiece is reached through a separately loaded module (sentencepiece_shim.cpp), kept
// out of the global symbol scope: its embedded protobuf-lite clashes with LibTorch's protobuf.
namespace {
struct SpmApi {
  void (*free_buffer)(void*) = nullptr;
  int (*train)(const char* const*, std::size_t, const char* const*, const char* const*, std::size_t,
               char**, std::size_t*, char**) = nullptr;
  void* (*load)(const char*, std::size_t, char**) = nullptr;
  void (*unload)(void*) = nullptr;
  int (*info)(void*, int) = nullptr;
  int (*encode)(void*, const char*, std::size_t, int**, std::size_t*, char**) = nullptr;
  int (*decode)(void*, const int*, std::size_t, char**, char**) = nullptr;

  std::string take_error(char* error) const {
    std::string message = error ? error : "unknown error";
    if (error) free_buffer(error);
    return message;
  }
};

template <class F>
void bind(void* handle, const char* name, F& fn, const std::string& path) {
  fn = reinterpret_cast<F>(dlsym(handle, name));
  if (!fn) throw DataError(path, "", name, "symbol missing from the sentencepiece module");
}

const SpmApi& spm_api() {
  // Loaded once per process (a library handle, not mutable state).
  static const SpmApi api = [] {
    const char* env = std::getenv("VLN_SENTENCEPIECE_MODULE");
#ifdef VLN_SPM_MODULE_PATH
    std::string path = env ? env : VLN_SPM_MODULE_PATH;
#else
    std::string path = env ? env : "libvln_sentencepiece.so";
#endif
    int flags = RTLD_NOW | RTLD_LOCAL;
#if !defined(VLN_UNDER_ASAN) && !defined(VLN_NO_DEEPBIND)
    flags |= RTLD_DEEPBIND;  // sentencepiece binds to its own protobuf (ASan forbids DEEPBIND)
#endif
    void* handle = dlopen(path.c_str(), flags);
    if (!handle && env == nullptr) handle = dlopen("libvln_sentencepiece.so", flags);
    if (!handle)
      throw DataError(path, "", "tokenizer.kind",
                      std::string("cannot load the sentencepiece module (set "
                                  "VLN_SENTENCEPIECE_MODULE to its path): ") +
                          dlerror());
    SpmApi a;
    bind(handle, "vln_spm_free", a.free_buffer, path);
    bind(handle, "vln_spm_train", a.train, path);
    bind(handle, "vln_spm_load", a.load, path);
    bind(handle, "vln_spm_unload", a.unload, path);
    bind(handle, "vln_spm_info", a.info, path);
    bind(handle, "vln_spm_encode", a.encode, path);
    bind(handle, "vln_spm_decode", a.decode, path);
    return a;
  }();
  return api;
}
}  // namespace

struct SentencePieceTokenizer::Impl {
  void* processor = nullptr;
  std::string bytes;
  int pieces = 0;
  ~Impl() {
    if (processor) spm_api().unload(processor);
  }
};

SentencePieceTokenizer::SentencePieceTokenizer(std::unique_ptr<Impl> impl)
    : impl_(std::move(impl)) {}
SentencePieceTokenizer::SentencePieceTokenizer(SentencePieceTokenizer&&) noexcept = default;
SentencePieceTokenizer& SentencePieceTokenizer::operator=(SentencePieceTokenizer&&) noexcept =
    default;
SentencePieceTokenizer::~SentencePieceTokenizer() = default;

SentencePieceTokenizer SentencePieceTokenizer::train(const std::vector<std::string>& sentences,
                                                     int vocab_size,
                                                     const std::string& model_type) {
  if (model_type != "unigram" && model_type != "bpe")
    throw DataError("recipe", "", "tokenizer.model_type",
                    "expected \"unigram\" or \"bpe\", got \"" + model_type + "\"");
  if (vocab_size < 8)
    throw DataError("recipe", "", "tokenizer.vocab_size",
                    "expected at least 8, got " + std::to_string(vocab_size));
  // Normalise like the word tokenizer (lower case) so both kinds see the same text.
  std::vector<std::string> lowered;
  lowered.reserve(sentences.size());
  for (const auto& s : sentences) {
    std::string text;
    for (const auto& token : split_sentence(s)) text += (text.empty() ? "" : " ") + token;
    if (!text.empty()) lowered.push_back(std::move(text));
  }
  if (lowered.empty()) throw DataError("tokenizer", "", "", "no training sentences");
  const std::vector<std::pair<std::string, std::string>> args = {
      {"model_type", model_type},
      {"vocab_size", std::to_string(vocab_size)},
      {"hard_vocab_limit", "false"},
      {"character_coverage", "1.0"},
      {"num_threads", "1"},
      {"input_sentence_size", "0"},
      {"shuffle_input_sentence", "false"},
      {"pad_id", "0"},
      {"unk_id", "1"},
      {"eos_id", "2"},
      {"bos_id", "3"},
      {"pad_piece", "<PAD>"},
      {"unk_piece", "<UNK>"},
      {"eos_piece", "<EOS>"},
      {"bos_piece", "<BOS>"},
      {"normalization_rule_name", "identity"},
  };
  std::vector<const char*> sentence_ptrs, keys, values;
  for (const auto& s : lowered) sentence_ptrs.push_back(s.c_str());
  for (const auto& [k, v] : args) {
    keys.push_back(k.c_str());
    values.push_back(v.c_str());
  }
  const auto& api = spm_api();
  char* proto = nullptr;
  char* error = nullptr;
  std::size_t proto_len = 0;
  if (api.train(sentence_ptrs.data(), sentence_ptrs.size(), keys.data(), values.data(), keys.size(),
                &proto, &proto_len, &error) != 0)
    throw DataError("tokenizer", "", "tokenizer.vocab_size",
                    "sentencepiece training failed: " + api.take_error(error));
  std::string model(proto, proto_len);
  api.free_buffer(proto);
  return from_bytes(model, "trained sentencepiece model");
}

SentencePieceTokenizer SentencePieceTokenizer::from_bytes(const std::string& model_proto,
                                                          const std::string& source) {
  const auto& api = spm_api();
  auto impl = std::make_unique<Impl>();
  char* error = nullptr;
  impl->processor = api.load(model_proto.data(), model_proto.size(), &error);
  if (!impl->processor)
    throw DataError(source, "", "", "not a sentencepiece model: " + api.take_error(error));
  if (api.info(impl->processor, 1) != kPadId || api.info(impl->processor, 2) != kUnkId ||
      api.info(impl->processor, 3) != kEosId || api.info(impl->processor, 4) != 3)
    throw DataError(source, "", "", "expected special ids <PAD>=0 <UNK>=1 <EOS>=2 <BOS>=3");
  impl->pieces = api.info(impl->processor, 0);
  impl->bytes = model_proto;
  return SentencePieceTokenizer(std::move(impl));
}

SentencePieceTokenizer SentencePieceTokenizer::load(const std::string& path) {
  return from_bytes(io::read_file(path), path);
}

int SentencePieceTokenizer::vocab_size() const {
  return impl_->pieces;
}

std::vector<int> SentencePieceTokenizer::encode(std::string_view text) const {
  std::string normalised;
  for (const auto& token : split_sentence(text))
    normalised += (normalised.empty() ? "" : " ") + token;
  const auto& api = spm_api();
  int* ids = nullptr;
  std::size_t n = 0;
  char* error = nullptr;
  if (api.encode(impl_->processor, normalised.data(), normalised.size(), &ids, &n, &error) != 0)
    VLN_CHECK(false, "sentencepiece encode failed: " << api.take_error(error));
  std::vector<int> out(ids, ids + n);
  api.free_buffer(ids);
  return out;
}

std::string SentencePieceTokenizer::decode(const std::vector<int>& ids) const {
  std::vector<int> kept;
  for (int id : ids)
    if ((id == kUnkId || id > kEosId) && id != bos_id() && id < vocab_size()) kept.push_back(id);
  const auto& api = spm_api();
  char* text = nullptr;
  char* error = nullptr;
  if (api.decode(impl_->processor, kept.data(), kept.size(), &text, &error) != 0)
    VLN_CHECK(false, "sentencepiece decode failed: " << api.take_error(error));
  std::string out(text);
  api.free_buffer(text);
  return out;
}

std::vector<std::string> SentencePieceTokenizer::tokens(const std::vector<int>& ids) const {
  return split_sentence(decode(ids));
}

std::string SentencePieceTokenizer::serialize() const {
  return impl_->bytes;
}

// ---- helpers ------------------------------------------------------------------------------
std::vector<std::int64_t> encode_seq2seq(const Tokenizer& tokenizer, std::string_view text,
                                         int max_length) {
  VLN_CHECK(max_length >= 1, "max_length=" << max_length);
  auto ids = tokenizer.encode(text);
  std::vector<std::int64_t> out(ids.rbegin(), ids.rend());
  out.push_back(tokenizer.eos_id());
  if (static_cast<int>(out.size()) > max_length) out.resize(static_cast<std::size_t>(max_length));
  return out;
}

std::unique_ptr<Tokenizer> load_tokenizer(const std::string& kind, const std::string& path,
                                          VocabularyConvention convention) {
  if (kind == "word") return std::make_unique<WordTokenizer>(WordTokenizer::load(path, convention));
  if (kind == "sentencepiece")
    return std::make_unique<SentencePieceTokenizer>(SentencePieceTokenizer::load(path));
  throw DataError(path, "", "tokenizer.kind",
                  "expected \"word\" or \"sentencepiece\", got \"" + kind + "\"");
}

}  // namespace vln::data
