// Reading what Python's torch.save writes, for importing the reference code bases'
// checkpoints: the zip format (PyTorch >= 1.6: data.pkl + data/<key> storages, the archive read
// by LibTorch's PyTorchStreamReader) and the legacy format before it (the reference code bases'
// own era: pickles followed by the raw storages). LibTorch 1.13's own torch::pickle_load turns
// every collections.OrderedDict into None - and a state_dict is an OrderedDict - so the pickle
// (protocols 2-5) is read here.
//
// The reader trusts nothing, as torch.load(weights_only=True) does: it runs no code, and a file
// that names any global outside the allow-list (the tensor rebuild functions, the storage types,
// collections.OrderedDict) anywhere - an optimizer slot, an object's state - is refused naming
// the global and where it sits. Storage sizes are checked against the file's bytes before
// anything is allocated. Every value lives in an arena owned by the TorchSaveFile, and values
// refer to each other by plain pointers, so the cycles a crafted pickle can build (a list that
// holds itself) own nothing and nothing outlives the read.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace vln::interop {

/// One unpickled Python value.
struct PyObject {
  enum class Kind {
    kNone,
    kBool,
    kInt,
    kBigInt,  ///< an integer of more than 8 bytes (torch.save's magic number): its bytes in text
    kFloat,
    kString,  ///< str or bytes
    kTuple,
    kList,
    kDict,
    kSet,
    kGlobal,  ///< an allowed global (a class or function of the allow-list) by "module.name"
    kTensor,
    kOpaque,  ///< a value whose meaning the reader does not need: the torch.device "cpu" etc.
  };
  Kind kind = Kind::kNone;
  std::int64_t integer = 0;  ///< kBool (0/1), kInt
  double real = 0;           ///< kFloat
  std::string text;          ///< kString; kBigInt: little-endian bytes; kGlobal: "module.name"
  std::vector<const PyObject*> items;                                ///< kTuple, kList, kSet
  std::vector<std::pair<const PyObject*, const PyObject*>> entries;  ///< kDict, insertion order
  const PyObject* state = nullptr;  ///< BUILD's state of this object, if any (walked for globals)
  torch::Tensor tensor;             ///< kTensor (CPU, owns its bytes)
};
using PyRef = const PyObject*;

/// The object a torch.save file holds and the arena that owns every value in it: a PyRef taken
/// from it is valid while the TorchSaveFile lives.
class TorchSaveFile {
 public:
  TorchSaveFile(std::string path, std::shared_ptr<std::deque<PyObject>> arena, PyRef root)
      : path_(std::move(path)), arena_(std::move(arena)), root_(root) {}
  const std::string& path() const { return path_; }
  PyRef root() const { return root_; }

 private:
  std::string path_;
  std::shared_ptr<std::deque<PyObject>> arena_;
  PyRef root_ = nullptr;
};

/// The object a torch.save file holds (zip or legacy format). DataError naming the file when it
/// is not a torch.save file (a plain pickle, another zip archive, anything else), when the
/// pickle names a global outside the allow-list (the message names it and its key path, e.g.
/// "encoder.optimizer"), when a storage declares more bytes than the file holds, or when the
/// pickle is damaged (with its byte offset).
TorchSaveFile read_torch_save(const std::string& path);

/// The value under string key `key` of dict `dict`, or nullptr (also when `dict` is no dict).
PyRef dict_item(PyRef dict, const std::string& key);

/// A state_dict: every entry must be string -> tensor, else DataError(path, field, ...).
/// Floating-point tensors come back as float32 (float64, float16 and bfloat16 are converted);
/// a NaN or infinite value, also one a float64 value becomes beyond float32's range, is refused
/// naming the tensor and the element. Other dtypes come back as they are.
std::map<std::string, torch::Tensor> tensor_dict(PyRef dict, const std::string& path,
                                                 const std::string& field);

}  // namespace vln::interop
