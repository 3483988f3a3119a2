// Connectivity JSON reading/writing (MatterSim format) and the lazily loading NavGraphSet.
#include <charconv>
#include <cmath>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/json.hpp"
#include "vln/graph/nav_graph.hpp"

namespace vln::graph {

namespace {

std::string record_name(std::size_t i, const std::string& image_id) {
  std::string name = "record " + std::to_string(i);
  if (!image_id.empty()) name += " (image_id " + image_id + ")";
  return name;
}

std::vector<bool> read_bool_array(const nlohmann::json& rec, const char* key,
                                  const std::string& file, const std::string& record) {
  auto it = rec.find(key);
  if (it == rec.end())
    throw DataError(file, record, key, "missing (expected an array of booleans)");
  if (!it->is_array())
    throw DataError(file, record, key,
                    std::string("expected an array of booleans, got ") + json::type_name(*it));
  std::vector<bool> out;
  out.reserve(it->size());
  for (std::size_t k = 0; k < it->size(); ++k) {
    const auto& v = (*it)[k];
    if (!v.is_boolean())
      throw DataError(
          file, record, key,
          "element " + std::to_string(k) + ": expected a boolean, got " + json::type_name(v));
    out.push_back(v.get<bool>());
  }
  return out;
}

std::vector<Panorama> parse_records(const nlohmann::json& root, const std::string& file) {
  if (!root.is_array())
    throw DataError(
        file, "", "",
        std::string("expected a JSON array of panorama records, got ") + json::type_name(root));
  std::vector<Panorama> out;
  out.reserve(root.size());
  for (std::size_t i = 0; i < root.size(); ++i) {
    const auto& rec = root[i];
    Panorama p;
    json::Context ctx{file, record_name(i, "")};
    p.image_id = json::get<std::string>(rec, "image_id", ctx, "a string");
    const std::string record = record_name(i, p.image_id);
    ctx.record = record;
    auto pose = rec.find("pose");
    if (pose == rec.end()) throw DataError(file, record, "pose", "missing (expected 16 numbers)");
    if (!pose->is_array() || pose->size() != 16)
      throw DataError(file, record, "pose",
                      std::string("expected an array of 16 numbers (row-major 4x4), got ") +
                          (pose->is_array() ? std::to_string(pose->size()) + " elements"
                                            : json::type_name(*pose)));
    for (std::size_t k = 0; k < 16; ++k) {
      const auto& v = (*pose)[k];
      if (!v.is_number())
        throw DataError(
            file, record, "pose",
            "element " + std::to_string(k) + ": expected a number, got " + json::type_name(v));
      p.pose[k] = v.get<double>();
    }
    p.included = json::get<bool>(rec, "included", ctx, "a boolean");
    p.visible = read_bool_array(rec, "visible", file, record);
    p.unobstructed = read_bool_array(rec, "unobstructed", file, record);
    auto h = rec.find("height");
    if (h != rec.end()) {
      if (!h->is_number())
        throw DataError(file, record, "height",
                        std::string("expected a number, got ") + json::type_name(*h));
      p.height = h->get<double>();
    }
    out.push_back(std::move(p));
  }
  return out;
}

// Fast reader: nlohmann SAX events straight into Panoramas, no DOM. It accepts only files that
// parse_records() accepts and gives the same values (numbers as get<double>() converts them); on
// anything else - malformed JSON, a wrong type, a missing or repeated key, a pose that is not 16
// numbers - it stops (a handler returns false) and the caller falls back to parse_records() for
// the exact error. Unknown keys are skipped, as there.
// Strings are copied out of the lexer's token buffer rather than moved: the buffer then keeps its
// capacity for the next token, which costs fewer allocations than regrowing it every time.
class ConnectivitySax {
 public:
  explicit ConnectivitySax(std::vector<Panorama>& out) : out_(out) {}

  bool complete() const { return state_ == State::kDone; }

  bool null() { return skip_scalar(); }
  bool boolean(bool value) {
    if (state_ == State::kBools) {
      bools_.push_back(value);
      return true;
    }
    if (state_ != State::kValue) return skip_scalar();
    if (field_ != kIncluded) return false;
    out_.back().included = value;
    state_ = State::kRecord;
    return true;
  }
  bool number_integer(std::int64_t value) { return number(static_cast<double>(value)); }
  bool number_unsigned(std::uint64_t value) { return number(static_cast<double>(value)); }
  bool number_float(double value, const std::string& /*text*/) { return number(value); }
  bool binary(nlohmann::json::binary_t& /*value*/) { return false; }
  bool parse_error(std::size_t /*byte*/, const std::string& /*token*/,
                   const nlohmann::json::exception& /*error*/) {
    return false;
  }

  bool string(std::string& value) {
    if (state_ != State::kValue) return skip_scalar();
    if (field_ != kImageId) return false;
    out_.back().image_id = value;
    state_ = State::kRecord;
    return true;
  }

  bool start_object(std::size_t /*elements*/) {
    if (skip_.active()) return skip_open();
    switch (state_) {
      case State::kList:
        out_.emplace_back();
        seen_ = 0;
        state_ = State::kRecord;
        return true;
      default: return false;
    }
  }

  bool key(std::string& name) {
    if (skip_.active()) return true;
    if (state_ != State::kRecord) return false;
    unsigned field = 0;
    if (name == "image_id") {
      field = kImageId;
    } else if (name == "pose") {
      field = kPose;
    } else if (name == "included") {
      field = kIncluded;
    } else if (name == "visible") {
      field = kVisible;
    } else if (name == "unobstructed") {
      field = kUnobstructed;
    } else if (name == "height") {
      field = kHeight;
    } else {
      skip_.begin();
      return true;
    }
    if (seen_ & field) return false;  // repeated key: the DOM keeps the last; let it decide
    seen_ |= field;
    field_ = field;
    state_ = State::kValue;
    return true;
  }

  bool end_object() {
    if (skip_.active()) return skip_close();
    constexpr unsigned required = kImageId | kPose | kIncluded | kVisible | kUnobstructed;
    if (state_ != State::kRecord || (seen_ & required) != required) return false;
    state_ = State::kList;
    return true;
  }

  bool start_array(std::size_t /*elements*/) {
    if (skip_.active()) return skip_open();
    switch (state_) {
      case State::kStart: state_ = State::kList; return true;
      case State::kValue:
        if (field_ == kPose) {
          pose_size_ = 0;
          state_ = State::kPose;
        } else if (field_ == kVisible || field_ == kUnobstructed) {
          bools_.clear();
          state_ = State::kBools;
        } else {
          return false;
        }
        return true;
      default: return false;
    }
  }

  bool end_array() {
    if (skip_.active()) return skip_close();
    switch (state_) {
      case State::kList: state_ = State::kDone; return true;
      case State::kPose:
        if (pose_size_ != 16) return false;
        state_ = State::kRecord;
        return true;
      case State::kBools:
        (field_ == kVisible ? out_.back().visible : out_.back().unobstructed)
            .assign(bools_.begin(), bools_.end());
        state_ = State::kRecord;
        return true;
      default: return false;
    }
  }

 private:
  enum class State {
    kStart,   // before the top-level list
    kList,    // in the list, between records
    kRecord,  // in a record object, between keys
    kValue,   // the value of field_ comes next
    kPose,    // inside the pose list
    kBools,   // inside the boolean list of field_ (visible or unobstructed)
    kDone,    // the top-level list has ended
  };
  // Keys of a record, as bits of seen_.
  static constexpr unsigned kImageId = 1, kPose = 2, kIncluded = 4, kVisible = 8,
                            kUnobstructed = 16, kHeight = 32;

  bool number(double value) {
    if (state_ == State::kPose) {
      if (pose_size_ == 16) return false;
      out_.back().pose[pose_size_++] = value;
      return true;
    }
    if (state_ != State::kValue) return skip_scalar();
    if (field_ != kHeight) return false;
    out_.back().height = value;
    state_ = State::kRecord;
    return true;
  }
  // Events inside an ignored key's value; any other unexpected event declines the file.
  bool skip_scalar() {
    if (!skip_.active()) return false;
    skip_.scalar();
    return true;
  }
  bool skip_open() {
    skip_.open();
    return true;
  }
  bool skip_close() {
    skip_.close();
    return true;
  }

  std::vector<Panorama>& out_;
  State state_ = State::kStart;
  unsigned field_ = 0;  // the key whose value is being read
  unsigned seen_ = 0;   // keys met so far in the current record
  std::size_t pose_size_ = 0;
  json::SkippedValue skip_;
  // The boolean list being read, one byte per flag (appending to a std::vector<bool> bit by bit
  // is an out-of-line call per element); kept across records so its capacity is reused.
  std::vector<char> bools_;
};

void append_bools(std::string& out, const std::vector<bool>& values) {
  out += '[';
  for (std::size_t k = 0; k < values.size(); ++k) {
    if (k) out += ',';
    out += values[k] ? "true" : "false";
  }
  out += ']';
}

void append_json_string(std::string& out, const std::string& text) {
  out += nlohmann::json(text).dump();
}

}  // namespace

std::string format_js_number(double value) {
  VLN_CHECK(std::isfinite(value), "cannot write a non-finite number as JSON: " << value);
  if (value == 0.0) return "0";  // also -0, as JavaScript prints it
  // Shortest round-trip digits in scientific form, e.g. "-4.03454e-05".
  char buf[64];
  auto res = std::to_chars(buf, buf + sizeof buf, value, std::chars_format::scientific);
  VLN_CHECK(res.ec == std::errc(), "to_chars failed");
  std::string sci(buf, res.ptr);
  std::string out;
  std::size_t pos = 0;
  if (sci[0] == '-') {
    out += '-';
    pos = 1;
  }
  const std::size_t e_pos = sci.find('e');
  std::string digits;
  for (std::size_t k = pos; k < e_pos; ++k)
    if (sci[k] != '.') digits += sci[k];
  const int exponent = std::stoi(sci.substr(e_pos + 1));
  // ECMAScript Number::toString: value = 0.d1d2...dk * 10^n with n = exponent + 1.
  const int k = static_cast<int>(digits.size());
  const int n = exponent + 1;
  if (k <= n && n <= 21) {
    out += digits;
    out.append(static_cast<std::size_t>(n - k), '0');
  } else if (0 < n && n <= 21) {
    out += digits.substr(0, static_cast<std::size_t>(n));
    out += '.';
    out += digits.substr(static_cast<std::size_t>(n));
  } else if (-6 < n && n <= 0) {
    out += "0.";
    out.append(static_cast<std::size_t>(-n), '0');
    out += digits;
  } else {
    out += digits[0];
    if (k > 1) {
      out += '.';
      out += digits.substr(1);
    }
    out += 'e';
    out += (n - 1 < 0) ? '-' : '+';
    out += std::to_string(std::abs(n - 1));
  }
  return out;
}

std::string write_connectivity(const std::vector<Panorama>& panoramas) {
  std::string out;
  out.reserve(panoramas.size() * panoramas.size() * 12 + 1024);
  out += '[';
  for (std::size_t i = 0; i < panoramas.size(); ++i) {
    const Panorama& p = panoramas[i];
    if (i) out += ',';
    out += "{\"image_id\":";
    append_json_string(out, p.image_id);
    out += ",\"pose\":[";
    for (std::size_t k = 0; k < 16; ++k) {
      if (k) out += ',';
      out += format_js_number(p.pose[k]);
    }
    out += "],\"included\":";
    out += p.included ? "true" : "false";
    out += ",\"visible\":";
    append_bools(out, p.visible);
    out += ",\"unobstructed\":";
    append_bools(out, p.unobstructed);
    if (p.height) {
      out += ",\"height\":";
      out += format_js_number(*p.height);
    }
    out += '}';
  }
  out += ']';
  return out;
}

ScanGraph read_connectivity(const std::string& path, const std::string& scan_id) {
  std::vector<Panorama> panoramas;
  {
    const io::FileBytes bytes(path);
    const std::string_view text = bytes.view();
    ConnectivitySax sax(panoramas);
    if (!nlohmann::json::sax_parse(text.begin(), text.end(), &sax) || !sax.complete()) {
      // The checked DOM reader gives the exact error (io::read_json: line and column of
      // malformed JSON; parse_records: the record and field), or reads what the fast one declined.
      panoramas = parse_records(io::read_json(path), path);
    }
  }
  return ScanGraph(scan_id, std::move(panoramas), path);
}

std::vector<std::string> read_scans_txt(const std::string& path) {
  return io::read_id_list(path);
}

// ---- NavGraphSet -----------------------------------------------------------------------------

struct NavGraphSet::Impl {
  struct Slot {
    std::once_flag once;
    std::unique_ptr<ScanGraph> graph;
  };
  std::map<std::string, std::unique_ptr<Slot>> slots;  // one per scan in scans.txt
};

NavGraphSet::NavGraphSet(std::string dir) : dir_(std::move(dir)), impl_(std::make_unique<Impl>()) {
  const std::string scans_file = dir_ + "/scans.txt";
  if (!io::exists(scans_file))
    throw DataError(scans_file, "", "",
                    "connectivity directory must contain scans.txt (one scan id per line)");
  scans_ = read_scans_txt(scans_file);
  for (const auto& s : scans_) impl_->slots.emplace(s, std::make_unique<Impl::Slot>());
}

NavGraphSet::~NavGraphSet() = default;

bool NavGraphSet::has_scan(const std::string& scan) const {
  return impl_->slots.count(scan) != 0;
}

const ScanGraph& NavGraphSet::scan(const std::string& scan) const {
  // The slot map is fixed after construction, so the look-up needs no lock; call_once
  // serialises the (possibly concurrent) first loads of one scan. A failed load throws out of
  // call_once, which leaves the flag unset so a later call retries.
  auto it = impl_->slots.find(scan);
  if (it == impl_->slots.end())
    throw DataError(dir_ + "/scans.txt", "", "scanId", "unknown scan '" + scan + "'");
  Impl::Slot& slot = *it->second;
  std::call_once(slot.once, [&] {
    slot.graph = std::make_unique<ScanGraph>(read_connectivity(connectivity_file(scan), scan));
  });
  return *slot.graph;
}

const ScanGraph& NavGraphSet::scan_for(const std::string& scan, const std::string& file,
                                       const std::string& record) const {
  if (!has_scan(scan))
    throw DataError(file, record, "scan",
                    "scan '" + scan + "' is not in " + dir_ + "/scans.txt (no connectivity)");
  const std::string connectivity = connectivity_file(scan);
  if (!io::exists(connectivity))
    throw DataError(
        file, record, "scan",
        "scan '" + scan + "' has no connectivity file (" + connectivity + " is missing)");
  return this->scan(scan);
}

std::string NavGraphSet::connectivity_file(const std::string& scan) const {
  return dir_ + "/" + scan + "_connectivity.json";
}

}  // namespace vln::graph
