// Reading what Python's torch.save writes, for importing the reference code bases'
// checkpoints: the zip format (PyTorch >= 1.6: data.pkl + data/<key> storages, the archive read
// by LibTorch's PyTorchStreamReader) and the legacy format before it (the reference code bases'
// own era: pickles followed by the raw storages). LibTorch 1.13's own torch::pickle_load turns
// every collections.OrderedDict into None - and a state_dict is an OrderedDict - so the pickle
// (protocols 2-4, the opcodes torch.save emits) is read here.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace vln::train {

struct PyObject;
using PyRef = std::shared_ptr<PyObject>;

/// One unpickled Python value. Classes other than the ones torch.save needs become kOpaque
/// (their constructor's name in `text`).
struct PyObject {
  enum class Kind {
    kNone,
    kBool,
    kInt,
    kFloat,
    kString,
    kTuple,
    kList,
    kDict,
    kGlobal,
    kTensor,
    kOpaque
  };
  Kind kind = Kind::kNone;
  std::int64_t integer = 0;                      ///< kBool (0/1), kInt
  double real = 0;                               ///< kFloat
  std::string text;                              ///< kString; kGlobal / kOpaque: "module.name"
  std::vector<PyRef> items;                      ///< kTuple, kList
  std::vector<std::pair<PyRef, PyRef>> entries;  ///< kDict, in insertion order
  torch::Tensor tensor;                          ///< kTensor (CPU, owns its bytes)
};

/// The object a torch.save file holds (zip or legacy format). A damaged archive, or a pickle
/// outside the supported subset -> DataError naming the file (and the pickle's byte offset).
PyRef read_torch_save(const std::string& path);

/// The value under string key `key` of dict `dict`, or nullptr (also when `dict` is no dict).
PyRef dict_item(const PyRef& dict, const std::string& key);

/// A state_dict: every entry must be string -> tensor, else DataError(path, field, ...).
std::map<std::string, torch::Tensor> tensor_dict(const PyRef& dict, const std::string& path,
                                                 const std::string& field);

}  // namespace vln::train
