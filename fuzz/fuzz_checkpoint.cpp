// Checkpoints. The first byte picks what the rest is:
//   even: a whole checkpoint file (the torch archive, as read_checkpoint_state reads it);
//   odd:  the checkpoint's metadata record (the header: format, iteration, signature, trainer
//         state, recipe), stored in an otherwise valid archive, so that the fuzzer reaches our
//         header parsing instead of spending its time in LibTorch's zip reader.
#include <sstream>

#include "fuzz_common.hpp"
#include "vln/train/checkpoint.hpp"

namespace {
std::string archive_with_meta(const std::string& meta) {
  torch::serialize::OutputArchive archive, model_archive;
  static torch::nn::Linear model(1, 1);
  model->save(model_archive);
  archive.write("model", model_archive);
  archive.write("meta", c10::IValue(meta));
  std::ostringstream bytes;
  archive.save_to(bytes);
  return bytes.str();
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  static const vln::fuzz::ScratchFile file("checkpoint.pt");
  const std::string rest = vln::fuzz::as_text(data + 1, size - 1);
  const auto& path = file.write((data[0] & 1) ? archive_with_meta(rest) : rest);
  vln::fuzz::expect_data_error_at_most([&] { (void)vln::train::read_checkpoint_state(path); });
  return 0;
}
