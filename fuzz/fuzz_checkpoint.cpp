// Checkpoints. The first byte picks what the rest is:
//   even: a whole checkpoint file as read_checkpoint_state reads it (the checksummed envelope
//         around the torch archive; a rest without the envelope's magic gets it prepended, so
//         that damaged bytes meet our envelope check - LibTorch's own archive reader, which
//         pre-envelope files still reach, crashes on some damaged inputs and is not ours to fix);
//   odd:  the checkpoint's metadata record (the header: format, iteration, signature, trainer
//         state, recipe), stored in an otherwise valid archive inside a valid envelope, so that
//         the fuzzer reaches our header parsing instead of spending its time in the zip reader.
#include <sstream>

#include "fuzz_common.hpp"
#include "vln/core/hash.hpp"
#include "vln/train/checkpoint.hpp"

namespace {
constexpr char kMagic[] = "VLNCKPT1";  // the envelope's, see src/train/checkpoint.cpp

std::string u64(std::uint64_t v) {
  std::string out;
  for (int i = 0; i < 8; ++i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
  return out;
}

std::string enveloped(const std::string& archive) {
  return std::string(kMagic, 8) + u64(archive.size()) + u64(vln::hash::content_hash(archive)) +
         archive;
}

std::string archive_with_meta(const std::string& meta) {
  torch::serialize::OutputArchive archive, model_archive;
  static torch::nn::Linear model(1, 1);
  model->save(model_archive);
  archive.write("model", model_archive);
  archive.write("meta", c10::IValue(meta));
  std::ostringstream bytes;
  archive.save_to(bytes);
  return enveloped(bytes.str());
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  static const vln::fuzz::ScratchFile file("checkpoint.pt");
  const std::string rest = vln::fuzz::as_text(data + 1, size - 1);
  const bool has_magic = rest.compare(0, 8, kMagic) == 0;
  const auto& path = file.write((data[0] & 1) ? archive_with_meta(rest)
                                : has_magic   ? rest
                                              : std::string(kMagic, 8) + rest);
  vln::fuzz::expect_data_error_at_most([&] { (void)vln::train::read_checkpoint_state(path); });
  return 0;
}
