// The torch.save reader on files written byte by byte: the legacy format's pickles as
// torch.save emits them (protocol 2), and the cases a hostile or damaged file can hold: a
// global outside the allow-list (named with its key path), a list that holds itself, a storage
// larger than the file, a plain pickle, NaN weights, float64 weights.
#include <caffe2/serialize/inline_container.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>

#include "../common/torch_save_bytes.hpp"
#include "vln/core/error.hpp"
#include "vln/interop/torch_pickle.hpp"

namespace fs = std::filesystem;
using vln::interop::read_torch_save;
using vln::interop::tensor_dict;
using namespace vln::test::torch_save_bytes;

namespace {

// {"w": tensor} as an OrderedDict.
std::string state_dict(const std::string& tensor_ops) {
  return ordered_dict() + unicode("w") + tensor_ops + "s";
}

std::string write(const std::string& name, const std::string& bytes) {
  const auto path = (fs::temp_directory_path() / ("vln_test_pickle_" + name)).string();
  std::ofstream(path, std::ios::binary) << bytes;
  return path;
}

// The message of the DataError reading (and taking the state dict of) `bytes` throws.
std::string refusal(const std::string& name, const std::string& bytes) {
  const auto path = write(name, bytes);
  try {
    const auto saved = read_torch_save(path);
    tensor_dict(saved.root(), path, "state_dict");
  } catch (const vln::DataError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(TorchPickle, LegacyStateDictReadsItsTensor) {
  const auto path = write("plain", legacy_file(state_dict(tensor("FloatStorage", "0", 3)), {"0"},
                                               floats({1.5f, -2.f, 0.25f})));
  const auto saved = read_torch_save(path);
  const auto tensors = tensor_dict(saved.root(), path, "");
  ASSERT_EQ(tensors.count("w"), 1u);
  EXPECT_TRUE(tensors.at("w").equal(torch::tensor({1.5f, -2.f, 0.25f})));
}

// PyTorch 0.3 pickled tensors with _rebuild_tensor (no requires_grad, no hooks) and Python 2
// pickled an OrderedDict as OrderedDict([[key, value], ...]).
TEST(TorchPickle, PyTorchZeroThreeAndPythonTwoLayoutsRead) {
  const std::string pid = "(" + unicode("storage") + global("torch", "FloatStorage") +
                          unicode("0") + unicode("cpu") + long8(2) + "N" + "tQ";
  const std::string v1 = global("torch._utils", "_rebuild_tensor") + "(" + pid + int1(0) +
                         long8(2) + "\x85" + int1(1) + "\x85" + "tR";
  const std::string py2_dict =
      global("collections", "OrderedDict") + "(](" + unicode("w") + v1 + "lat" + "R";
  const auto path = write("py2", legacy_file(py2_dict, {"0"}, floats({4.f, 5.f})));
  const auto saved = read_torch_save(path);
  EXPECT_TRUE(tensor_dict(saved.root(), path, "").at("w").equal(torch::tensor({4.f, 5.f})));
}

TEST(TorchPickle, Float64WeightsBecomeFloat32AndNonFiniteOnesAreRefused) {
  const auto path = write("double", legacy_file(state_dict(tensor("DoubleStorage", "0", 2)), {"0"},
                                                doubles({0.5, -3.25})));
  const auto saved = read_torch_save(path);
  const auto w = tensor_dict(saved.root(), path, "").at("w");
  EXPECT_EQ(w.scalar_type(), torch::kFloat);
  EXPECT_TRUE(w.equal(torch::tensor({0.5f, -3.25f})));
  const auto nan = refusal("nan", legacy_file(state_dict(tensor("FloatStorage", "0", 3)), {"0"},
                                              floats({0.f, 1.f, std::nanf("")})));
  EXPECT_NE(nan.find("state_dict.w"), std::string::npos) << nan;
  EXPECT_NE(nan.find("element 2"), std::string::npos) << nan;
  const auto huge = refusal(
      "huge", legacy_file(state_dict(tensor("DoubleStorage", "0", 1)), {"0"}, doubles({1e300})));
  EXPECT_NE(huge.find("beyond float32's range"), std::string::npos) << huge;
}

TEST(TorchPickle, AGlobalOutsideTheAllowListIsRefusedWithItsKeyPath) {
  // {"encoder": {"state_dict": {...}, "optimizer": os.system("echo")}}: nothing is called.
  const std::string evil = global("os", "system") + "(" + unicode("echo") + "tR";
  const std::string object = "}" + unicode("encoder") + "}(" + unicode("state_dict") +
                             state_dict(tensor("FloatStorage", "0", 1)) + unicode("optimizer") +
                             evil + "us";
  const auto message = refusal("evil", legacy_file(object, {"0"}, floats({1.f})));
  EXPECT_NE(message.find("os.system"), std::string::npos) << message;
  EXPECT_NE(message.find("key encoder.optimizer"), std::string::npos) << message;
  // Unreachable from the object (popped at once): still refused, by byte offset.
  const auto popped = refusal("popped", legacy_file(global("builtins", "eval") + "0" +
                                                        state_dict(tensor("FloatStorage", "0", 1)),
                                                    {"0"}, floats({1.f})));
  EXPECT_NE(popped.find("builtins.eval at byte"), std::string::npos) << popped;
}

TEST(TorchPickle, AListThatHoldsItselfIsReadAndReleased) {
  // l = []; l.append(l): EMPTY_LIST, BINPUT 0, BINGET 0, APPEND. The arena owns both ends.
  const char ops[] =
      "]q\x00h\x00"
      "a";
  const auto path = write("cycle", legacy_file(std::string(ops, sizeof ops - 1), {}, ""));
  const auto saved = read_torch_save(path);
  ASSERT_EQ(saved.root()->kind, vln::interop::PyObject::Kind::kList);
  ASSERT_EQ(saved.root()->items.size(), 1u);
  EXPECT_EQ(saved.root()->items[0], saved.root());
  EXPECT_THROW(tensor_dict(saved.root(), path, "state_dict"), vln::DataError);
}

TEST(TorchPickle, StorageLargerThanTheFileIsRefusedBeforeAllocating) {
  // 2^31 floats declared, 4 bytes given.
  const auto message =
      refusal("big", legacy_file(state_dict(tensor("FloatStorage", "0", std::int64_t{1} << 31)),
                                 {"0"}, floats({1.f})));
  EXPECT_NE(message.find("declares 2147483648 elements"), std::string::npos) << message;
  const auto negative =
      refusal("negative", legacy_file(state_dict(tensor("FloatStorage", "0", -4)), {"0"}, ""));
  EXPECT_NE(negative.find("declares -4 elements"), std::string::npos) << negative;
}

TEST(TorchPickle, NotATorchSaveFileSaysSo) {
  // pickle.dumps({"a": 1}, protocol=4)
  const char raw[] =
      "\x80\x04\x95\x0a\x00\x00\x00\x00\x00\x00\x00}\x94\x8c\x01"
      "a\x94K\x01s.";
  const std::string plain(raw, sizeof raw - 1);
  EXPECT_NE(refusal("plain_pickle", plain).find("a plain pickle"), std::string::npos);
  EXPECT_NE(refusal("text", "encoder.weight 1 2 3\n").find("neither a zip archive nor a pickle"),
            std::string::npos);
  // A zip archive without data.pkl (not torch.save's).
  std::string zip;
  caffe2::serialize::PyTorchStreamWriter writer([&zip](const void* bytes, std::size_t n) {
    zip.append(static_cast<const char*>(bytes), n);
    return n;
  });
  writer.writeRecord("notes.txt", "hi", 2);
  writer.writeEndOfFile();
  EXPECT_NE(refusal("zip", zip).find("without data.pkl"), std::string::npos);
}

TEST(TorchPickle, DamagedPickleNamesTheByte) {
  auto bytes = legacy_file(state_dict(tensor("FloatStorage", "0", 1)), {"0"}, floats({1.f}));
  bytes.resize(bytes.size() / 2);
  const auto message = refusal("truncated", bytes);
  EXPECT_NE(message.find("byte "), std::string::npos) << message;
}
