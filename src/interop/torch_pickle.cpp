#include "vln/interop/torch_pickle.hpp"

#include <caffe2/serialize/inline_container.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <set>
#include <unordered_set>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"

namespace vln::interop {

namespace {

using Kind = PyObject::Kind;

// More values than any checkpoint holds (a state dict and its optimiser state are thousands):
// a file that builds more is refused before it exhausts memory.
constexpr std::size_t kMaxValues = 10'000'000;
// torch.save's legacy magic number 0x1950a86a20f9469cfc6c, little-endian, as LONG1 pickles it.
constexpr char kLegacyMagic[] = "\x6c\xfc\x9c\x46\xf9\x20\x6a\xa8\x50\x19";
constexpr std::size_t kLegacyMagicSize = 10;
constexpr std::int64_t kLegacyProtocolVersion = 1001;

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

// The globals a torch.save'd state dict or checkpoint may name (torch.load(weights_only=True)'s
// allow-list, less the sparse, quantized and meta tensor rebuilds vln never imports).
bool allowed_global(const std::string& name) {
  static const std::set<std::string> functions = {
      "collections.OrderedDict",
      "torch._utils._rebuild_tensor",
      "torch._utils._rebuild_tensor_v2",
      "torch._utils._rebuild_parameter",
      "torch._utils._rebuild_parameter_with_state",
  };
  return functions.count(name) || storage_dtype(name) != c10::ScalarType::Undefined;
}

bool is_tensor_rebuild(const std::string& name) {
  return name == "torch._utils._rebuild_tensor" || name == "torch._utils._rebuild_tensor_v2";
}

bool is_parameter_rebuild(const std::string& name) {
  return name == "torch._utils._rebuild_parameter" ||
         name == "torch._utils._rebuild_parameter_with_state";
}

std::string hex_byte(unsigned char op) {
  char hex[5];
  std::snprintf(hex, sizeof hex, "0x%02x", op);
  return hex;
}

// The pickle virtual machine for the opcodes of the binary protocols (2 to 5) that containers,
// numbers, strings, globals and persistent ids need. Values go into `arena`; nothing is called.
class Unpickler {
 public:
  /// `archive` null: the legacy format, whose storages follow the pickles in `bytes`.
  Unpickler(std::string bytes, caffe2::serialize::PyTorchStreamReader* archive, std::string path,
            std::size_t file_size)
      : bytes_(std::move(bytes)),
        archive_(archive),
        path_(std::move(path)),
        file_size_(file_size),
        arena_(std::make_shared<std::deque<PyObject>>()) {}

  /// One pickle from the current position to its STOP.
  PyObject* run() {
    stack_.clear();
    marks_.clear();
    memo_.clear();
    while (true) {
      op_at_ = at_;
      const auto op = static_cast<unsigned char>(take(1)[0]);
      if (op == '.') break;
      step(op);
    }
    if (stack_.size() != 1) fail("expected one object on the stack at STOP");
    return stack_.back();
  }

  /// The legacy format after its pickles: for each key of the sorted key list, the storage's
  /// element count (int64, little-endian) and its bytes.
  void read_legacy_storages(const PyObject& keys) {
    for (const auto* key : keys.items) {
      if (key->kind != Kind::kString) fail("a storage key that is not a string");
      auto it = storages_.find(key->text);
      if (it == storages_.end()) fail("storage " + key->text + " is not used by the object");
      auto& tensor = it->second->tensor;
      const auto count = unsigned_le(8);
      if (count != static_cast<std::uint64_t>(tensor.numel()))
        fail("storage " + key->text + " holds " + std::to_string(count) +
             " elements, its tensors declared " + std::to_string(tensor.numel()));
      const auto bytes = static_cast<std::size_t>(count) * tensor.element_size();
      std::memcpy(tensor.data_ptr(), take(bytes).data(), bytes);
    }
  }

  std::size_t position() const { return at_; }
  std::shared_ptr<std::deque<PyObject>> arena() const { return arena_; }

  /// The first global outside the allow-list, with the byte offset of its opcode; null if none.
  const std::pair<const PyObject*, std::size_t>* first_forbidden() const {
    return forbidden_.empty() ? nullptr : &forbidden_.front();
  }

  [[noreturn]] void fail(const std::string& problem) const {
    throw DataError(path_, archive_ ? "data.pkl" : "", "byte " + std::to_string(op_at_),
                    problem + " (not a torch.save file this reader accepts)");
  }

 private:
  PyObject* make(Kind kind) {
    if (arena_->size() >= kMaxValues) fail("more than " + std::to_string(kMaxValues) + " values");
    auto& out = arena_->emplace_back();
    out.kind = kind;
    return &out;
  }
  PyObject* make_int(std::int64_t value, Kind kind = Kind::kInt) {
    auto* out = make(kind);
    out->integer = value;
    return out;
  }
  PyObject* make_text(std::string_view text, Kind kind) {
    auto* out = make(kind);
    out->text = std::string(text);
    return out;
  }

  std::string_view take(std::uint64_t n) {
    if (n > bytes_.size() - at_) fail("truncated pickle");
    std::string_view out(bytes_.data() + at_, static_cast<std::size_t>(n));
    at_ += static_cast<std::size_t>(n);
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
  void push(PyObject* value) { stack_.push_back(value); }
  // As Python's unpickler, a MARK starts a new stack: nothing below it can be popped or read
  // until POP_MARK / a container opcode takes the MARK away.
  std::size_t stack_floor() const { return marks_.empty() ? 0 : marks_.back(); }
  PyObject* pop() {
    if (stack_.size() <= stack_floor()) fail("stack underflow");
    auto* out = stack_.back();
    stack_.pop_back();
    return out;
  }
  std::vector<PyObject*> pop_to_mark() {
    if (marks_.empty()) fail("no MARK");
    std::vector<PyObject*> out(stack_.begin() + static_cast<std::ptrdiff_t>(marks_.back()),
                               stack_.end());
    stack_.resize(marks_.back());
    marks_.pop_back();
    return out;
  }
  PyObject* top() {
    if (stack_.size() <= stack_floor()) fail("stack underflow");
    return stack_.back();
  }
  PyObject* container(Kind kind, std::vector<PyObject*> items) {
    auto* out = make(kind);
    out->items.assign(items.begin(), items.end());
    return out;
  }
  void memo_get(std::uint64_t key) {
    auto it = memo_.find(key);
    if (it == memo_.end()) fail("memo key " + std::to_string(key) + " unset");
    push(it->second);
  }
  void memo_put(std::uint64_t key) { memo_[key] = top(); }

  void step(unsigned char op);
  bool step_number(unsigned char op);
  bool step_text(unsigned char op);
  bool step_container(unsigned char op);
  bool step_stack(unsigned char op);
  void push_long(std::size_t n);
  void push_global(const std::string& module, const std::string& name);
  void append_to(PyObject* target, const std::vector<PyObject*>& values, Kind expected);
  void set_items(const std::vector<PyObject*>& flat);
  void reduce();
  PyObject* ordered_dict(const PyObject& args);
  PyObject* load_storage(const PyObject& pid);
  std::int64_t checked_storage_bytes(std::int64_t count, torch::ScalarType dtype);
  PyObject* rebuild_tensor(const PyObject& args);

  std::string bytes_;
  caffe2::serialize::PyTorchStreamReader* archive_;
  std::string path_;
  std::size_t file_size_;
  std::size_t at_ = 0, op_at_ = 0;
  std::shared_ptr<std::deque<PyObject>> arena_;
  std::vector<PyObject*> stack_;
  std::vector<std::size_t> marks_;
  std::map<std::uint64_t, PyObject*> memo_;
  std::map<std::string, PyObject*> storages_;
  std::uint64_t declared_storage_bytes_ = 0;
  std::vector<std::pair<const PyObject*, std::size_t>> forbidden_;
};

bool Unpickler::step_number(unsigned char op) {
  switch (op) {
    case 'N': push(make(Kind::kNone)); return true;
    case 0x88: push(make_int(1, Kind::kBool)); return true;
    case 0x89: push(make_int(0, Kind::kBool)); return true;
    case 'K': push(make_int(static_cast<std::int64_t>(unsigned_le(1)))); return true;
    case 'M': push(make_int(static_cast<std::int64_t>(unsigned_le(2)))); return true;
    case 'J': push(make_int(static_cast<std::int32_t>(unsigned_le(4)))); return true;
    case 0x8a: push_long(static_cast<std::size_t>(unsigned_le(1))); return true;  // LONG1
    case 0x8b: {                                                                  // LONG4
      const auto n = unsigned_le(4);
      if (n > bytes_.size()) fail("truncated pickle");
      push_long(static_cast<std::size_t>(n));
      return true;
    }
    case 'G': {  // BINFLOAT, big-endian
      auto raw = take(8);
      std::uint64_t v = 0;
      for (int i = 0; i < 8; ++i) v = (v << 8) | static_cast<unsigned char>(raw[i]);
      auto* f = make(Kind::kFloat);
      std::memcpy(&f->real, &v, 8);
      push(f);
      return true;
    }
    default: return false;
  }
}

// LONG1/LONG4: little-endian two's complement of n bytes; more than 8 stay bytes (kBigInt).
void Unpickler::push_long(std::size_t n) {
  if (n > 8) {
    push(make_text(take(n), Kind::kBigInt));
    return;
  }
  std::uint64_t v = n ? unsigned_le(n) : 0;
  if (n && n < 8 && (v >> (8 * n - 1)) & 1) v |= ~std::uint64_t{0} << (8 * n);
  push(make_int(static_cast<std::int64_t>(v)));
}

bool Unpickler::step_text(unsigned char op) {
  switch (op) {
    case 'X':  // BINUNICODE
    case 'T':  // BINSTRING
    case 'B':  // BINBYTES
      push(make_text(take(unsigned_le(4)), Kind::kString));
      return true;
    case 0x8c:  // SHORT_BINUNICODE
    case 'U':   // SHORT_BINSTRING
    case 'C':   // SHORT_BINBYTES
      push(make_text(take(unsigned_le(1)), Kind::kString));
      return true;
    case 0x8d:  // BINUNICODE8
    case 0x8e:  // BINBYTES8
      push(make_text(take(unsigned_le(8)), Kind::kString));
      return true;
    case 'c': {  // GLOBAL
      auto module = line();
      push_global(module, line());
      return true;
    }
    case 0x93: {  // STACK_GLOBAL
      auto* name = pop();
      auto* module = pop();
      if (name->kind != Kind::kString || module->kind != Kind::kString)
        fail("STACK_GLOBAL of something that is not a module and a name");
      push_global(module->text, name->text);
      return true;
    }
    default: return false;
  }
}

// A global of the allow-list becomes kGlobal; any other is kept as an opaque value and
// recorded, so that the read fails naming it and where it sits (first_forbidden).
void Unpickler::push_global(const std::string& module, const std::string& name) {
  const std::string full = module + "." + name;
  if (allowed_global(full)) {
    push(make_text(full, Kind::kGlobal));
    return;
  }
  auto* value = make_text(full, Kind::kOpaque);
  forbidden_.emplace_back(value, op_at_);
  push(value);
}

bool Unpickler::step_container(unsigned char op) {
  switch (op) {
    case '}': push(make(Kind::kDict)); return true;
    case ']': push(make(Kind::kList)); return true;
    case ')': push(make(Kind::kTuple)); return true;
    case 0x8f: push(make(Kind::kSet)); return true;  // EMPTY_SET
    case 't': push(container(Kind::kTuple, pop_to_mark())); return true;
    case 'l': push(container(Kind::kList, pop_to_mark())); return true;
    case 0x91: push(container(Kind::kSet, pop_to_mark())); return true;  // FROZENSET
    case 'd': {
      const auto flat = pop_to_mark();
      push(make(Kind::kDict));
      set_items(flat);
      return true;
    }
    case 0x85:
    case 0x86:
    case 0x87: {
      const std::size_t n = op - 0x84u;
      if (stack_.size() < stack_floor() + n) fail("stack underflow");
      std::vector<PyObject*> items(stack_.end() - static_cast<std::ptrdiff_t>(n), stack_.end());
      stack_.resize(stack_.size() - n);
      push(container(Kind::kTuple, std::move(items)));
      return true;
    }
    case 'a': {
      auto* value = pop();
      append_to(top(), {value}, Kind::kList);
      return true;
    }
    case 'e': {
      auto values = pop_to_mark();
      append_to(top(), values, Kind::kList);
      return true;
    }
    case 0x90: {  // ADDITEMS
      auto values = pop_to_mark();
      append_to(top(), values, Kind::kSet);
      return true;
    }
    case 's': {
      auto* value = pop();
      auto* key = pop();
      set_items({key, value});
      return true;
    }
    case 'u': set_items(pop_to_mark()); return true;
    default: return false;
  }
}

void Unpickler::append_to(PyObject* target, const std::vector<PyObject*>& values, Kind expected) {
  if (target->kind != expected)
    fail(std::string(expected == Kind::kList ? "APPEND" : "ADDITEMS") +
         " on something that is not a " + (expected == Kind::kList ? "list" : "set"));
  target->items.insert(target->items.end(), values.begin(), values.end());
}

void Unpickler::set_items(const std::vector<PyObject*>& flat) {
  auto* dict = top();
  if (dict->kind != Kind::kDict) fail("SETITEM on something that is not a dict");
  if (flat.size() % 2) fail("SETITEMS with a key but no value");
  for (std::size_t i = 0; i + 1 < flat.size(); i += 2)
    dict->entries.emplace_back(flat[i], flat[i + 1]);
}

bool Unpickler::step_stack(unsigned char op) {
  switch (op) {
    case '(': marks_.push_back(stack_.size()); return true;
    case '0': pop(); return true;          // POP
    case '1': pop_to_mark(); return true;  // POP_MARK
    case '2': push(top()); return true;    // DUP
    case 'q': memo_put(unsigned_le(1)); return true;
    case 'r': memo_put(unsigned_le(4)); return true;
    case 0x94: memo_put(memo_.size()); return true;  // MEMOIZE
    case 'h': memo_get(unsigned_le(1)); return true;
    case 'j': memo_get(unsigned_le(4)); return true;
    default: return false;
  }
}

void Unpickler::step(unsigned char op) {
  if (step_number(op) || step_text(op) || step_container(op) || step_stack(op)) return;
  switch (op) {
    case 0x80: take(1); return;  // PROTO
    case 0x95: take(8); return;  // FRAME
    case 'Q': push(load_storage(*pop())); return;
    case 'R':
    case 0x81: reduce(); return;  // REDUCE, NEWOBJ (cls, args): the same for what is allowed
    case 'b': {                   // BUILD: the state is kept (and searched for globals), unused
      auto* state = pop();
      top()->state = state;
      return;
    }
    default: fail("unsupported pickle opcode " + hex_byte(op));
  }
}

void Unpickler::reduce() {
  auto* args = pop();
  auto* callable = pop();
  if (args->kind != Kind::kTuple) fail("REDUCE with arguments that are not a tuple");
  if (callable->kind == Kind::kOpaque) {  // a forbidden global: its call stays opaque
    auto* out = container(Kind::kOpaque, {callable, args});
    out->text = callable->text + "(...)";
    push(out);
    return;
  }
  if (callable->kind != Kind::kGlobal) fail("REDUCE of something that is not a global");
  const std::string& name = callable->text;
  if (name == "collections.OrderedDict") {
    push(ordered_dict(*args));
  } else if (is_tensor_rebuild(name)) {
    push(rebuild_tensor(*args));
  } else if (is_parameter_rebuild(name)) {
    if (args->items.empty() || args->items[0]->kind != Kind::kTensor)
      fail(name + " of something that is not a tensor");
    // The tensor is the arena's (made mutable there); only the public view is const.
    push(const_cast<PyObject*>(args->items[0]));
  } else {
    fail("REDUCE of " + name + ", which is not a constructor");
  }
}

// OrderedDict() (Python 3: the items follow as SETITEMS) or OrderedDict([[key, value], ...])
// (Python 2's __reduce__).
PyObject* Unpickler::ordered_dict(const PyObject& args) {
  auto* out = make(Kind::kDict);
  if (args.items.empty()) return out;
  const auto* items = args.items[0];
  if (args.items.size() != 1 || items->kind != Kind::kList)
    fail("OrderedDict with arguments other than a list of items");
  for (const auto* pair : items->items) {
    if ((pair->kind != Kind::kList && pair->kind != Kind::kTuple) || pair->items.size() != 2)
      fail("an OrderedDict item that is not a [key, value] pair");
    out->entries.emplace_back(pair->items[0], pair->items[1]);
  }
  return out;
}

// Elements x element size, refused when it overflows or exceeds what the file can hold.
std::int64_t Unpickler::checked_storage_bytes(std::int64_t count, torch::ScalarType dtype) {
  const auto element = static_cast<std::int64_t>(c10::elementSize(dtype));
  std::int64_t bytes = 0;
  if (count < 0 || __builtin_mul_overflow(count, element, &bytes) ||
      static_cast<std::uint64_t>(bytes) > file_size_)
    fail("a storage declares " + std::to_string(count) + " elements of " + std::to_string(element) +
         " bytes, more than the file's " + std::to_string(file_size_) + " bytes");
  return bytes;
}

// ('storage', storage type, key, location, element count[, view metadata]).
PyObject* Unpickler::load_storage(const PyObject& pid) {
  const auto& f = pid.items;
  if (pid.kind != Kind::kTuple || f.size() < 5 || f[0]->kind != Kind::kString ||
      f[0]->text != "storage" || f[1]->kind != Kind::kGlobal || f[2]->kind != Kind::kString ||
      f[4]->kind != Kind::kInt)
    fail("persistent id is not a storage");
  const std::string& key = f[2]->text;
  if (auto it = storages_.find(key); it != storages_.end()) return it->second;
  const auto dtype = storage_dtype(f[1]->text);
  if (dtype == c10::ScalarType::Undefined) fail("unsupported storage type " + f[1]->text);
  const auto count = f[4]->integer;
  const auto bytes = checked_storage_bytes(count, dtype);
  auto* storage = make(Kind::kTensor);
  storages_[key] = storage;
  if (!archive_) {  // legacy: the bytes come after the pickles (read_legacy_storages)
    declared_storage_bytes_ += static_cast<std::uint64_t>(bytes);
    if (declared_storage_bytes_ > file_size_)
      fail("the storages declare more bytes than the file's " + std::to_string(file_size_));
    storage->tensor = torch::zeros({count}, dtype);
    return storage;
  }
  const std::string record = "data/" + key;
  if (!archive_->hasRecord(record)) fail("the archive has no record " + record);
  auto [data, size] = archive_->getRecord(record);
  if (size != static_cast<std::size_t>(bytes))
    fail("storage " + key + " declares " + std::to_string(bytes) + " bytes, its record holds " +
         std::to_string(size));
  storage->tensor = torch::empty({count}, dtype);
  if (bytes > 0)
    std::memcpy(storage->tensor.data_ptr(), data.get(), static_cast<std::size_t>(bytes));
  return storage;
}

// _rebuild_tensor(_v2)(storage, storage_offset, size, stride, ...): a view of the storage.
PyObject* Unpickler::rebuild_tensor(const PyObject& args) {
  const auto& a = args.items;
  if (a.size() < 4 || a[0]->kind != Kind::kTensor || a[1]->kind != Kind::kInt ||
      a[2]->kind != Kind::kTuple || a[3]->kind != Kind::kTuple ||
      a[2]->items.size() != a[3]->items.size())
    fail("bad tensor rebuild arguments");
  auto ints = [&](const PyObject& tuple) {
    std::vector<std::int64_t> out;
    for (const auto* v : tuple.items) {
      if (v->kind != Kind::kInt || v->integer < 0) fail("a tensor size or stride that is not >= 0");
      out.push_back(v->integer);
    }
    return out;
  };
  const auto sizes = ints(*a[2]), strides = ints(*a[3]);
  std::int64_t last = a[1]->integer;  // the furthest element the view reaches must exist
  bool empty = false, overflow = last < 0;
  for (std::size_t i = 0; i < sizes.size(); ++i) {
    empty = empty || sizes[i] == 0;
    std::int64_t reach = 0;
    if (sizes[i] > 0)
      overflow = overflow || __builtin_mul_overflow(sizes[i] - 1, strides[i], &reach) ||
                 __builtin_add_overflow(last, reach, &last);
  }
  if (overflow || (!empty && last >= a[0]->tensor.numel())) fail("tensor view outside its storage");
  auto* out = make(Kind::kTensor);
  // A view of the storage: a legacy file fills the storage after the pickle.
  out->tensor = a[0]->tensor.as_strided(sizes, strides, a[1]->integer);
  return out;
}

// ---- Where a value sits, for the error naming a forbidden global ---------------------------

std::string key_text(PyRef key) {
  switch (key->kind) {
    case Kind::kString: return key->text;
    case Kind::kInt: return std::to_string(key->integer);
    default: return "<key>";
  }
}

// The key path from `root` to `target` ("encoder.optimizer.state", "param_groups[0]"), walking
// dict values, container items and BUILD states once each; nullopt when unreachable.
std::optional<std::string> path_to(PyRef root, PyRef target) {
  struct Frame {
    PyRef value;
    std::string path;
  };
  std::vector<Frame> todo = {{root, ""}};
  std::unordered_set<PyRef> seen;
  while (!todo.empty()) {
    auto [value, path] = std::move(todo.back());
    todo.pop_back();
    if (value == target) return path;
    if (!seen.insert(value).second) continue;
    if (value->state) todo.push_back({value->state, path});
    for (auto it = value->entries.rbegin(); it != value->entries.rend(); ++it) {
      const auto name = key_text(it->first);
      todo.push_back({it->second, path.empty() ? name : path + "." + name});
      todo.push_back({it->first, path});
    }
    for (std::size_t i = value->items.size(); i-- > 0;)
      todo.push_back({value->items[i],
                      value->kind == Kind::kOpaque ? path : path + "[" + std::to_string(i) + "]"});
  }
  return std::nullopt;
}

void refuse_forbidden(const Unpickler& unpickler, PyRef root, const std::string& path) {
  const auto* forbidden = unpickler.first_forbidden();
  if (!forbidden) return;
  const auto where = root ? path_to(root, forbidden->first) : std::nullopt;
  const std::string at = where ? (where->empty() ? "the top level" : "key " + *where)
                               : "byte " + std::to_string(forbidden->second);
  throw DataError(path, where ? *where : "", "global",
                  "the pickle names " + forbidden->first->text + " at " + at +
                      ": only tensors, storages, OrderedDict and plain containers and numbers "
                      "are read (as torch.load(weights_only=True)); vln runs no code from a "
                      "checkpoint");
}

// ---- The two formats ------------------------------------------------------------------------

std::size_t skip_proto_and_frame(const std::string& bytes) {
  std::size_t at = 0;
  if (bytes.size() >= 2 && static_cast<unsigned char>(bytes[0]) == 0x80) at = 2;
  if (bytes.size() >= at + 9 && static_cast<unsigned char>(bytes[at]) == 0x95) at += 9;
  return at;
}

// torch.save's legacy files begin with the pickled magic number; a plain pickle does not.
void require_legacy_magic(const std::string& bytes, const std::string& path) {
  const bool pickle = !bytes.empty() && static_cast<unsigned char>(bytes[0]) == 0x80;
  const auto at = skip_proto_and_frame(bytes);
  const bool magic = bytes.size() >= at + 2 + kLegacyMagicSize &&
                     static_cast<unsigned char>(bytes[at]) == 0x8a &&
                     static_cast<unsigned char>(bytes[at + 1]) == kLegacyMagicSize &&
                     std::memcmp(bytes.data() + at + 2, kLegacyMagic, kLegacyMagicSize) == 0;
  if (magic) return;
  throw DataError(path, "", "",
                  pickle ? "not a torch.save file: a plain pickle (torch.save's files are a zip "
                           "archive or begin with its magic number 0x1950a86a20f9469cfc6c)"
                         : "not a torch.save file: neither a zip archive nor a pickle");
}

// torch.save's format before PyTorch 1.6 (and with _use_new_zipfile_serialization=False): the
// pickles magic number, protocol version, system info, the object, the sorted storage keys;
// then the storages' bytes.
TorchSaveFile read_legacy(const std::string& path) {
  auto bytes = io::read_file(path);
  require_legacy_magic(bytes, path);
  const auto size = bytes.size();
  Unpickler unpickler(std::move(bytes), nullptr, path, size);
  PyObject* object = nullptr;
  try {
    unpickler.run();  // the magic number, checked above
    const auto* protocol = unpickler.run();
    if (protocol->kind != Kind::kInt || protocol->integer != kLegacyProtocolVersion)
      unpickler.fail("a protocol version other than torch.save's 1001");
    unpickler.run();  // system info
    object = unpickler.run();
    refuse_forbidden(unpickler, object, path);
    const auto* keys = unpickler.run();
    refuse_forbidden(unpickler, object, path);
    if (keys->kind != Kind::kList) unpickler.fail("no storage key list after the object");
    unpickler.read_legacy_storages(*keys);
  } catch (const DataError&) {
    refuse_forbidden(unpickler, object, path);  // a forbidden global is the first thing to say
    throw;
  }
  return TorchSaveFile(path, unpickler.arena(), object);
}

bool starts_with_zip_magic(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  char magic[4] = {};
  in.read(magic, 4);
  return in.gcount() == 4 && std::memcmp(magic, "PK\x03\x04", 4) == 0;
}

TorchSaveFile read_zip(const std::string& path) {
  caffe2::serialize::PyTorchStreamReader archive(path);
  if (!archive.hasRecord("data.pkl"))
    throw DataError(path, "", "data.pkl",
                    "a zip archive without data.pkl: not a torch.save file (a TorchScript "
                    "module or another archive?)");
  auto [data, size] = archive.getRecord("data.pkl");
  std::string pickle(static_cast<const char*>(data.get()), size);
  Unpickler unpickler(std::move(pickle), &archive, path,
                      static_cast<std::size_t>(std::filesystem::file_size(path)));
  PyObject* object = nullptr;
  try {
    object = unpickler.run();
  } catch (const DataError&) {
    refuse_forbidden(unpickler, nullptr, path);
    throw;
  }
  refuse_forbidden(unpickler, object, path);
  return TorchSaveFile(path, unpickler.arena(), object);
}

}  // namespace

TorchSaveFile read_torch_save(const std::string& path) {
  if (!io::exists(path)) throw DataError(path, "", "", "no such file");
  try {
    return starts_with_zip_magic(path) ? read_zip(path) : read_legacy(path);
  } catch (const c10::Error& e) {
    throw DataError(
        path, "", "",
        "not a torch.save file this reader accepts: " + std::string(e.what_without_backtrace()));
  }
}

PyRef dict_item(PyRef dict, const std::string& key) {
  if (!dict || dict->kind != Kind::kDict) return nullptr;
  for (const auto& [k, v] : dict->entries)
    if (k->kind == Kind::kString && k->text == key) return v;
  return nullptr;
}

namespace {
// float32 values of a floating tensor; non-finite values refused naming the tensor.
torch::Tensor as_finite_float(const torch::Tensor& value, const std::string& path,
                              const std::string& name) {
  auto out = value.scalar_type() == torch::kFloat ? value : value.to(torch::kFloat);
  const auto finite = torch::isfinite(out).reshape({-1});
  if (finite.numel() == 0 || finite.all().item<bool>()) return out;
  const auto element = (~finite).nonzero()[0].item<std::int64_t>();
  const double original = value.reshape({-1})[element].item<double>();
  throw DataError(path, "", name,
                  "element " + std::to_string(element) + " is " + std::to_string(original) +
                      (std::isfinite(original) ? " (beyond float32's range)" : "") +
                      ": weights must be finite float32 values");
}
}  // namespace

std::map<std::string, torch::Tensor> tensor_dict(PyRef dict, const std::string& path,
                                                 const std::string& field) {
  if (!dict || dict->kind != Kind::kDict)
    throw DataError(path, "", field, "expected a state_dict (a dict of tensors)");
  std::map<std::string, torch::Tensor> out;
  for (const auto& [k, v] : dict->entries) {
    if (k->kind != Kind::kString)
      throw DataError(path, "", field, "a state_dict key that is not a string");
    const auto name = field.empty() ? k->text : field + "." + k->text;
    if (v->kind != Kind::kTensor) throw DataError(path, "", name, "expected a tensor");
    if (out.count(k->text)) throw DataError(path, "", name, "a key given twice");
    out[k->text] =
        v->tensor.is_floating_point() ? as_finite_float(v->tensor, path, name) : v->tensor;
  }
  return out;
}

}  // namespace vln::interop
