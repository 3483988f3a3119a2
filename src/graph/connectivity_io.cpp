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
#include "vln/core/json_records.hpp"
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

// The fast reader's format (core/json_records.hpp): image_id, pose (16 numbers), included,
// visible and unobstructed (lists of booleans), height (numbers as get<double>()); other keys
// are skipped, as parse_records() does.
class ConnectivityFormat {
 public:
  explicit ConnectivityFormat(std::vector<Panorama>& out) : out_(out) {}

  int field(const std::string& key) const {
    static const char* const names[] = {"image_id", "pose",         "included",
                                        "visible",  "unobstructed", "height"};
    return json::field_index(key, names);
  }
  unsigned required() const {
    return bit(kImageId) | bit(kPose) | bit(kIncluded) | bit(kVisible) | bit(kUnobstructed);
  }
  void begin_record() { out_.emplace_back(); }
  bool end_record(unsigned /*seen*/) { return true; }

  bool string_value(int field, int depth, const std::string& value) {
    if (field != kImageId || depth != 0) return false;
    out_.back().image_id = value;
    return true;
  }
  bool number_value(int field, int depth, double value, const std::int64_t* /*integer*/) {
    if (field == kPose && depth == 1) {
      if (pose_size_ == 16) return false;
      out_.back().pose[pose_size_++] = value;
      return true;
    }
    if (field != kHeight || depth != 0) return false;
    out_.back().height = value;
    return true;
  }
  bool bool_value(int field, int depth, bool value) {
    if (depth == 1) {  // open_list admits a list of visible, unobstructed or pose only
      if (field == kPose) return false;
      bools_.push_back(value);
      return true;
    }
    if (field != kIncluded || depth != 0) return false;
    out_.back().included = value;
    return true;
  }
  bool open_list(int field, int depth) {
    if (depth != 0) return false;
    if (field == kPose) {
      pose_size_ = 0;
      return true;
    }
    if (field != kVisible && field != kUnobstructed) return false;
    bools_.clear();
    return true;
  }
  bool close_list(int field, int /*depth*/) {
    if (field == kPose) return pose_size_ == 16;
    (field == kVisible ? out_.back().visible : out_.back().unobstructed)
        .assign(bools_.begin(), bools_.end());
    return true;
  }

 private:
  static constexpr int kImageId = 0, kPose = 1, kIncluded = 2, kVisible = 3, kUnobstructed = 4,
                       kHeight = 5;
  static constexpr unsigned bit(int field) { return 1u << field; }

  std::vector<Panorama>& out_;
  std::size_t pose_size_ = 0;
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
    ConnectivityFormat format(panoramas);
    if (!json::read_records(text, format)) {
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
