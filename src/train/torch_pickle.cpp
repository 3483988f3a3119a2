#include "vln/train/torch_pickle.hpp"

#include <caffe2/serialize/inline_container.h>

#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"

namespace vln::train {

namespace {

using Kind = PyObject::Kind;

PyRef make(Kind kind) {
  auto out = std::make_shared<PyObject>();
  out->kind = kind;
  return out;
}

PyRef make_int(std::int64_t value, Kind kind = Kind::kInt) {
  auto out = make(kind);
  out->integer = value;
  return out;
}

PyRef make_text(std::string text, Kind kind) {
  auto out = make(kind);
  out->text = std::move(text);
  return out;
}

torch::ScalarType storage_dtype(const std::string& storage_class) {
  static const std::map<std::string, torch::ScalarType> types = {
      {"torch.FloatStorage", torch::kFloat}, {"torch.DoubleStorage", torch::kDouble},
      {"torch.HalfStorage", torch::kHalf},   {"torch.BFloat16Storage", torch::kBFloat16},
      {"torch.LongStorage", torch::kLong},   {"torch.IntStorage", torch::kInt},
      {"torch.ShortStorage", torch::kShort}, {"torch.CharStorage", torch::kChar},
      {"torch.ByteStorage", torch::kByte},   {"torch.BoolStorage", torch::kBool}};
  auto it = types.find(storage_class);
  if (it == types.end()) return c10::ScalarType::Undefined;
  return it->second;
}

// The pickle virtual machine for the opcodes torch.save emits (protocols 2 to 4).
class Unpickler {
 public:
  /// `archive` null: the legacy format, whose storages follow the pickles in `bytes`.
  Unpickler(std::string bytes, caffe2::serialize::PyTorchStreamReader* archive, std::string path)
      : bytes_(std::move(bytes)), archive_(archive), path_(std::move(path)) {}

  /// One pickle from the current position to its STOP.
  PyRef run() {
    stack_.clear();
    marks_.clear();
    memo_.clear();
    while (true) {
      const auto op = static_cast<unsigned char>(take(1)[0]);
      if (op == '.') break;
      step(op);
    }
    if (stack_.size() != 1) fail("expected one object on the stack at STOP");
    return stack_.back();
  }

  /// The legacy format after its pickles: for each key of the sorted key list, the storage's
  /// element count (int64, little-endian) and its bytes.
  void read_legacy_storages(const PyRef& keys) {
    for (const auto& key : keys->items) {
      auto it = storages_.find(key->text);
      if (it == storages_.end()) fail("storage " + key->text + " is not used by the object");
      auto& tensor = it->second->tensor;
      const auto count = static_cast<std::int64_t>(unsigned_le(8));
      if (count != tensor.numel()) fail("storage " + key->text + " has another size");
      const auto bytes = static_cast<std::size_t>(count) * tensor.element_size();
      std::memcpy(tensor.data_ptr(), take(bytes).data(), bytes);
    }
  }

 private:
  [[noreturn]] void fail(const std::string& problem) const {
    throw DataError(path_, "data.pkl", "byte " + std::to_string(at_),
                    problem + " (not a torch.save file this reader supports)");
  }

  std::string_view take(std::size_t n) {
    if (n > bytes_.size() - at_) fail("truncated pickle");
    std::string_view out(bytes_.data() + at_, n);
    at_ += n;
    return out;
  }
  std::uint64_t unsigned_le(std::size_t n) {
    auto raw = take(n);
    std::uint64_t v = 0;
    for (std::size_t i = 0; i < n; ++i)
      v |= static_cast<std::uint64_t>(static_cast<unsigned char>(raw[i])) << (8 * i);
    return v;
  }
  std::string line() {
    const auto end = bytes_.find('\n', at_);
    if (end == std::string::npos) fail("truncated pickle line");
    std::string out = bytes_.substr(at_, end - at_);
    at_ = end + 1;
    return out;
  }
  // As Python's unpickler, a MARK starts a new stack: nothing below it can be popped or read
  // until POP_MARK / a container opcode takes the MARK away.
  std::size_t stack_floor() const { return marks_.empty() ? 0 : marks_.back(); }
  PyRef pop() {
    if (stack_.size() <= stack_floor()) fail("stack underflow");
    auto out = stack_.back();
    stack_.pop_back();
    return out;
  }
  std::vector<PyRef> pop_to_mark() {
    if (marks_.empty()) fail("no MARK");
    std::vector<PyRef> out(stack_.begin() + static_cast<std::ptrdiff_t>(marks_.back()),
                           stack_.end());
    stack_.resize(marks_.back());
    marks_.pop_back();
    return out;
  }
  PyRef& top() {
    if (stack_.size() <= stack_floor()) fail("stack underflow");
    return stack_.back();
  }
  void push_tuple(std::vector<PyRef> items) {
    auto t = make(Kind::kTuple);
    t->items = std::move(items);
    stack_.push_back(t);
  }
  void memo_get(std::uint64_t key) {
    auto it = memo_.find(key);
    if (it == memo_.end()) fail("memo key " + std::to_string(key) + " unset");
    stack_.push_back(it->second);
  }

  void step(unsigned char op);
  bool step_value(unsigned char op);
  bool step_container(unsigned char op);
  void set_items(std::vector<PyRef> flat);
  void reduce();
  PyRef load_storage(const PyRef& pid);
  PyRef rebuild_tensor(const PyRef& args);

  std::string bytes_;
  caffe2::serialize::PyTorchStreamReader* archive_;
  std::string path_;
  std::size_t at_ = 0;
  std::vector<PyRef> stack_;
  std::vector<std::size_t> marks_;
  std::map<std::uint64_t, PyRef> memo_;
  std::map<std::string, PyRef> storages_;
};

bool Unpickler::step_value(unsigned char op) {
  switch (op) {
    case 0x80: take(1); return true;  // PROTO
    case 0x95: take(8); return true;  // FRAME
    case 'N': stack_.push_back(make(Kind::kNone)); return true;
    case 0x88: stack_.push_back(make_int(1, Kind::kBool)); return true;
    case 0x89: stack_.push_back(make_int(0, Kind::kBool)); return true;
    case 'K': stack_.push_back(make_int(static_cast<std::int64_t>(unsigned_le(1)))); return true;
    case 'M': stack_.push_back(make_int(static_cast<std::int64_t>(unsigned_le(2)))); return true;
    case 'J': stack_.push_back(make_int(static_cast<std::int32_t>(unsigned_le(4)))); return true;
    case 0x8a: {  // LONG1: little-endian two's complement of n <= 8 bytes
      const auto n = static_cast<std::size_t>(unsigned_le(1));
      if (n > 8) {  // only the legacy format's magic number: kept opaque
        take(n);
        stack_.push_back(make_text("int", Kind::kOpaque));
        return true;
      }
      std::uint64_t v = n ? unsigned_le(n) : 0;
      if (n && n < 8 && (v >> (8 * n - 1)) & 1) v |= ~std::uint64_t{0} << (8 * n);
      stack_.push_back(make_int(static_cast<std::int64_t>(v)));
      return true;
    }
    case 'G': {  // BINFLOAT, big-endian
      auto raw = take(8);
      std::uint64_t v = 0;
      for (int i = 0; i < 8; ++i) v = (v << 8) | static_cast<unsigned char>(raw[i]);
      auto f = make(Kind::kFloat);
      std::memcpy(&f->real, &v, 8);
      stack_.push_back(f);
      return true;
    }
    case 'X':
      stack_.push_back(make_text(std::string(take(unsigned_le(4))), Kind::kString));
      return true;
    case 0x8c:
    case 'U':
      stack_.push_back(make_text(std::string(take(unsigned_le(1))), Kind::kString));
      return true;
    case 'T':
      stack_.push_back(make_text(std::string(take(unsigned_le(4))), Kind::kString));
      return true;
    case 'c': {
      auto module = line();
      stack_.push_back(make_text(module + "." + line(), Kind::kGlobal));
      return true;
    }
    default: return false;
  }
}

bool Unpickler::step_container(unsigned char op) {
  switch (op) {
    case '}': stack_.push_back(make(Kind::kDict)); return true;
    case ']': stack_.push_back(make(Kind::kList)); return true;
    case ')': push_tuple({}); return true;
    case '(': marks_.push_back(stack_.size()); return true;
    case 't': push_tuple(pop_to_mark()); return true;
    case 0x85:
    case 0x86:
    case 0x87: {
      const std::size_t n = op - 0x84u;
      if (stack_.size() < stack_floor() + n) fail("stack underflow");
      std::vector<PyRef> items(stack_.end() - static_cast<std::ptrdiff_t>(n), stack_.end());
      stack_.resize(stack_.size() - n);
      push_tuple(std::move(items));
      return true;
    }
    case 'a': {
      auto value = pop();
      top()->items.push_back(value);
      return true;
    }
    case 'e': {
      auto values = pop_to_mark();
      auto& list = top()->items;
      list.insert(list.end(), values.begin(), values.end());
      return true;
    }
    case 's': {
      auto value = pop();
      auto key = pop();
      set_items({key, value});
      return true;
    }
    case 'u': set_items(pop_to_mark()); return true;
    default: return false;
  }
}

void Unpickler::set_items(std::vector<PyRef> flat) {
  auto& dict = top();
  if (dict->kind != Kind::kDict) fail("SETITEM on something that is not a dict");
  for (std::size_t i = 0; i + 1 < flat.size(); i += 2)
    dict->entries.emplace_back(flat[i], flat[i + 1]);
}

void Unpickler::step(unsigned char op) {
  if (step_value(op) || step_container(op)) return;
  switch (op) {
    case 'q': memo_[unsigned_le(1)] = top(); return;
    case 'r': memo_[unsigned_le(4)] = top(); return;
    case 0x94: memo_[memo_.size()] = top(); return;  // MEMOIZE
    case 'h': memo_get(unsigned_le(1)); return;
    case 'j': memo_get(unsigned_le(4)); return;
    case 'Q': stack_.push_back(load_storage(pop())); return;
    case 'R': reduce(); return;
    case 'b': pop(); return;  // BUILD: object state (an OrderedDict's _metadata) is not needed
    default:
      fail("unsupported pickle opcode 0x" + [op] {
        char hex[3];
        std::snprintf(hex, sizeof hex, "%02x", op);
        return std::string(hex);
      }());
  }
}

void Unpickler::reduce() {
  auto args = pop();
  auto callable = pop();
  if (callable->kind != Kind::kGlobal) fail("REDUCE of something that is not a class");
  const std::string& name = callable->text;
  if (name == "collections.OrderedDict") {
    stack_.push_back(make(Kind::kDict));
  } else if (name == "torch._utils._rebuild_tensor_v2") {
    stack_.push_back(rebuild_tensor(args));
  } else if (name == "torch._utils._rebuild_parameter") {
    if (args->items.empty() || args->items[0]->kind != Kind::kTensor) fail("bad parameter");
    stack_.push_back(args->items[0]);
  } else {
    stack_.push_back(make_text(name, Kind::kOpaque));
  }
}

PyRef Unpickler::load_storage(const PyRef& pid) {
  const auto& f = pid->items;
  if (pid->kind != Kind::kTuple || f.size() < 5 || f[0]->text != "storage" ||
      f[1]->kind != Kind::kGlobal || f[2]->kind != Kind::kString)
    fail("persistent id is not a storage");
  const std::string& key = f[2]->text;
  if (auto it = storages_.find(key); it != storages_.end()) return it->second;
  const auto dtype = storage_dtype(f[1]->text);
  if (dtype == c10::ScalarType::Undefined) fail("unsupported storage type " + f[1]->text);
  auto storage = make(Kind::kTensor);
  storages_[key] = storage;
  if (!archive_) {  // legacy: the bytes come after the pickles (read_legacy_storages)
    if (f[4]->kind != Kind::kInt || f[4]->integer < 0) fail("bad storage size");
    storage->tensor = torch::zeros({f[4]->integer}, dtype);
    return storage;
  }
  const std::string record = "data/" + key;
  if (!archive_->hasRecord(record)) fail("the archive has no record " + record);
  auto [data, size] = archive_->getRecord(record);
  const auto element = static_cast<std::int64_t>(c10::elementSize(dtype));
  storage->tensor = torch::empty({static_cast<std::int64_t>(size) / element}, dtype);
  std::memcpy(storage->tensor.data_ptr(), data.get(), storage->tensor.numel() * element);
  return storage;
}

PyRef Unpickler::rebuild_tensor(const PyRef& args) {
  const auto& a = args->items;
  if (args->kind != Kind::kTuple || a.size() < 4 || a[0]->kind != Kind::kTensor)
    fail("bad _rebuild_tensor_v2 arguments");
  auto ints = [&](const PyRef& tuple) {
    std::vector<std::int64_t> out;
    for (const auto& v : tuple->items) out.push_back(v->integer);
    return out;
  };
  const auto sizes = ints(a[2]), strides = ints(a[3]);
  std::int64_t last = a[1]->integer;  // the furthest element the view reaches must exist
  bool empty = false;
  for (std::size_t i = 0; i < sizes.size() && i < strides.size(); ++i) {
    empty = empty || sizes[i] == 0;
    if (sizes[i] > 0) last += (sizes[i] - 1) * strides[i];
  }
  if (sizes.size() != strides.size() || (!empty && last >= a[0]->tensor.numel()))
    fail("tensor view outside its storage");
  auto out = make(Kind::kTensor);
  // A view of the storage: a legacy file fills the storage after the pickle.
  out->tensor = a[0]->tensor.as_strided(sizes, strides, a[1]->integer);
  return out;
}

}  // namespace

namespace {
// torch.save's format before PyTorch 1.6 (and with _use_new_zipfile_serialization=False): the
// pickles magic number, protocol version, system info, the object, the sorted storage keys;
// then the storages' bytes.
PyRef read_legacy(const std::string& path) {
  Unpickler unpickler(io::read_file(path), nullptr, path);
  for (int header = 0; header < 3; ++header) unpickler.run();
  auto object = unpickler.run();
  auto keys = unpickler.run();
  if (keys->kind != PyObject::Kind::kList)
    throw DataError(path, "", "", "legacy torch.save file without its storage key list");
  unpickler.read_legacy_storages(keys);
  return object;
}

bool starts_with_zip_magic(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  char magic[4] = {};
  in.read(magic, 4);
  return in.gcount() == 4 && std::memcmp(magic, "PK\x03\x04", 4) == 0;
}
}  // namespace

PyRef read_torch_save(const std::string& path) {
  if (!io::exists(path)) throw DataError(path, "", "", "no such file");
  if (!starts_with_zip_magic(path)) return read_legacy(path);
  try {
    caffe2::serialize::PyTorchStreamReader archive(path);
    auto [data, size] = archive.getRecord("data.pkl");
    std::string pickle(static_cast<const char*>(data.get()), size);
    return Unpickler(std::move(pickle), &archive, path).run();
  } catch (const c10::Error& e) {
    throw DataError(path, "", "",
                    "not a torch.save zip archive: " + std::string(e.what_without_backtrace()));
  }
}

PyRef dict_item(const PyRef& dict, const std::string& key) {
  if (!dict || dict->kind != PyObject::Kind::kDict) return nullptr;
  for (const auto& [k, v] : dict->entries)
    if (k->kind == PyObject::Kind::kString && k->text == key) return v;
  return nullptr;
}

std::map<std::string, torch::Tensor> tensor_dict(const PyRef& dict, const std::string& path,
                                                 const std::string& field) {
  if (!dict || dict->kind != PyObject::Kind::kDict)
    throw DataError(path, "", field, "expected a state_dict (a dict of tensors)");
  std::map<std::string, torch::Tensor> out;
  for (const auto& [k, v] : dict->entries) {
    if (k->kind != PyObject::Kind::kString || v->kind != PyObject::Kind::kTensor)
      throw DataError(path, "", field + "." + k->text, "expected a tensor");
    out[k->text] = v->tensor;
  }
  return out;
}

}  // namespace vln::train
