// A tiny C interface over sentencepiece, built as its own loadable module.
//
// Why: Debian's libsentencepiece embeds (and exports) its own protobuf-lite, while LibTorch
// loads the system libprotobuf.so.32. With both in the global symbol scope the dynamic linker
// mixes the two protobuf versions and the process crashes while loading. tokenizer.cpp
// therefore dlopen()s this module with RTLD_LOCAL | RTLD_DEEPBIND, which keeps sentencepiece's
// symbols private to it. Nothing here throws across the C boundary.
#include <sentencepiece_processor.h>
#include <sentencepiece_trainer.h>

#include <cstdlib>
#include <cstring>
#include <string>
#include <unordered_map>
#include <vector>

namespace sentencepiece::logging {
void SetMinLogLevel(int v);
int GetMinLogLevel();
}  // namespace sentencepiece::logging

namespace {
char* copy_string(const std::string& s) {
  char* out = static_cast<char*>(std::malloc(s.size() + 1));
  if (out) std::memcpy(out, s.c_str(), s.size() + 1);
  return out;
}

class VectorIterator : public sentencepiece::SentenceIterator {
 public:
  VectorIterator(const char* const* sentences, std::size_t n) : sentences_(sentences), n_(n) {
    if (n_ > 0) value_ = sentences_[0];
  }
  bool done() const override { return index_ >= n_; }
  void Next() override {
    ++index_;
    if (index_ < n_) value_ = sentences_[index_];
  }
  const std::string& value() const override { return value_; }
  sentencepiece::util::Status status() const override { return {}; }

 private:
  const char* const* sentences_;
  std::size_t n_, index_ = 0;
  std::string value_;
};
}  // namespace

extern "C" {

void vln_spm_free(void* p) { std::free(p); }

int vln_spm_train(const char* const* sentences, std::size_t n_sentences, const char* const* keys,
                  const char* const* values, std::size_t n_args, char** proto,
                  std::size_t* proto_len, char** error) {
  try {
    std::unordered_map<std::string, std::string> args;
    for (std::size_t i = 0; i < n_args; ++i) args[keys[i]] = values[i];
    VectorIterator iterator(sentences, n_sentences);
    std::string model;
    int old_level = sentencepiece::logging::GetMinLogLevel();
    sentencepiece::logging::SetMinLogLevel(2);  // no training chatter
    auto status = sentencepiece::SentencePieceTrainer::Train(args, &iterator, &model);
    sentencepiece::logging::SetMinLogLevel(old_level);
    if (!status.ok()) {
      *error = copy_string(status.ToString());
      return 1;
    }
    *proto = static_cast<char*>(std::malloc(model.size()));
    std::memcpy(*proto, model.data(), model.size());
    *proto_len = model.size();
    return 0;
  } catch (const std::exception& e) {
    *error = copy_string(e.what());
    return 1;
  }
}

void* vln_spm_load(const char* proto, std::size_t len, char** error) {
  try {
    auto* processor = new sentencepiece::SentencePieceProcessor();
    auto status = processor->LoadFromSerializedProto(std::string(proto, len));
    if (!status.ok()) {
      *error = copy_string(status.ToString());
      delete processor;
      return nullptr;
    }
    return processor;
  } catch (const std::exception& e) {
    *error = copy_string(e.what());
    return nullptr;
  }
}

void vln_spm_unload(void* processor) {
  delete static_cast<sentencepiece::SentencePieceProcessor*>(processor);
}

/// which: 0 piece count, 1 pad, 2 unk, 3 eos, 4 bos
int vln_spm_info(void* processor, int which) {
  auto* p = static_cast<sentencepiece::SentencePieceProcessor*>(processor);
  switch (which) {
    case 0: return p->GetPieceSize();
    case 1: return p->pad_id();
    case 2: return p->unk_id();
    case 3: return p->eos_id();
    case 4: return p->bos_id();
    default: return -1;
  }
}

int vln_spm_encode(void* processor, const char* text, std::size_t len, int** ids,
                   std::size_t* n_ids, char** error) {
  try {
    std::vector<int> out;
    auto status = static_cast<sentencepiece::SentencePieceProcessor*>(processor)->Encode(
        std::string(text, len), &out);
    if (!status.ok()) {
      *error = copy_string(status.ToString());
      return 1;
    }
    *ids = static_cast<int*>(std::malloc(sizeof(int) * (out.size() + 1)));
    std::memcpy(*ids, out.data(), sizeof(int) * out.size());
    *n_ids = out.size();
    return 0;
  } catch (const std::exception& e) {
    *error = copy_string(e.what());
    return 1;
  }
}

int vln_spm_decode(void* processor, const int* ids, std::size_t n_ids, char** text,
                   char** error) {
  try {
    std::string out;
    auto status = static_cast<sentencepiece::SentencePieceProcessor*>(processor)->Decode(
        std::vector<int>(ids, ids + n_ids), &out);
    if (!status.ok()) {
      *error = copy_string(status.ToString());
      return 1;
    }
    *text = copy_string(out);
    return 0;
  } catch (const std::exception& e) {
    *error = copy_string(e.what());
    return 1;
  }
}

}  // extern "C"
