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
#include "vln/train/checkpoint.hpp"

namespace {
std::string archive_with_meta(const std::string& meta) {
  torch::serialize::OutputArchive archive, model_archive;
  static torch::nn::Linear model = [] {
    torch::manual_seed(1);  // the same archive bytes in every run: a fixed seed repeats itself
    return torch::nn::Linear(1, 1);
  }();
  model->save(model_archive);
  archive.write("model", model_archive);
  archive.write("meta", c10::IValue(meta));
  std::ostringstream bytes;
  archive.save_to(bytes);
  return vln::train::checkpoint_file_bytes(bytes.str());
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  static const vln::fuzz::ScratchFile file("checkpoint.pt");
  const std::string rest = vln::fuzz::as_text(data + 1, size - 1);
  const auto& path =
      file.write((data[0] & 1)                               ? archive_with_meta(rest)
                 : vln::train::has_checkpoint_envelope(rest) ? rest
                                                             : std::string("VLNCKPT1") + rest);
  vln::fuzz::expect_data_error_at_most([&] { (void)vln::train::read_checkpoint_state(path); });
  return 0;
}
