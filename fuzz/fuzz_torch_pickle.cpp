// torch.save files, as vln_import reads the reference code bases' checkpoints. The first byte
// picks what the rest is:
//   even: the whole file, read as the legacy format: our unpickler and our storage layout only
//         (a rest that starts with the zip magic has its first byte changed, so that LibTorch's
//         zip reader, which is not ours to fix, is not what gets fuzzed);
//   odd:  data.pkl inside a valid zip archive (LibTorch's writer) that also holds a 64-byte
//         storage "data/0", so that the fuzzer reaches our unpickler's persistent ids.
// Both then go through tensor_dict, as an import does with a state_dict.
#include <caffe2/serialize/inline_container.h>

#include "fuzz_common.hpp"
#include "vln/interop/torch_pickle.hpp"

namespace {
std::string zip_with_pickle(const std::string& pickle) {
  std::string out;
  caffe2::serialize::PyTorchStreamWriter writer([&out](const void* bytes, std::size_t n) {
    out.append(static_cast<const char*>(bytes), n);
    return n;
  });
  const std::string storage(64, '\x01');
  writer.writeRecord("data.pkl", pickle.data(), pickle.size());
  writer.writeRecord("data/0", storage.data(), storage.size());
  writer.writeEndOfFile();
  return out;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  static const vln::fuzz::ScratchFile file("torch_save.pt");
  std::string rest = vln::fuzz::as_text(data + 1, size - 1);
  if (data[0] & 1) {
    rest = zip_with_pickle(rest);
  } else if (rest.rfind("PK", 0) == 0) {
    rest[0] = 'Q';
  }
  const auto& path = file.write(rest);
  vln::fuzz::expect_data_error_at_most([&] {
    const auto saved = vln::interop::read_torch_save(path);
    (void)vln::interop::tensor_dict(saved.root(), path, "state_dict");
  });
  return 0;
}
