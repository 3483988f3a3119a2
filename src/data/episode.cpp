#include "vln/data/episode.hpp"

#include <iterator>
#include <nlohmann/json.hpp>
#include <unordered_set>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/json.hpp"
#include "vln/core/json_records.hpp"
#include "vln/data/pyjson.hpp"

namespace vln::data {

namespace {

std::vector<std::string> string_list(const nlohmann::json& obj, const std::string& key,
                                     const json::Context& ctx, bool require_non_empty) {
  auto list = json::get<nlohmann::json>(obj, key, ctx, "a list of strings");
  if (!list.is_array())
    throw DataError(ctx.file, ctx.record, key,
                    std::string("expected a list of strings, got ") + json::type_name(list));
  if (require_non_empty && list.empty())
    throw DataError(ctx.file, ctx.record, key, "expected a non-empty list of strings");
  std::vector<std::string> out;
  out.reserve(list.size());
  for (std::size_t i = 0; i < list.size(); ++i) {
    if (!list[i].is_string())
      throw DataError(ctx.file, ctx.record, key + "[" + std::to_string(i) + "]",
                      std::string("expected a string, got ") + json::type_name(list[i]));
    out.push_back(list[i].get<std::string>());
  }
  return out;
}

double number_field(const nlohmann::json& obj, const std::string& key, const json::Context& ctx) {
  auto value = json::get<nlohmann::json>(obj, key, ctx, "a number");
  if (!value.is_number())
    throw DataError(ctx.file, ctx.record, key,
                    std::string("expected a number, got ") + json::type_name(value));
  return value.get<double>();
}

// The validating reader: builds a DOM and checks it. It is the specification of every error
// message; parse_r2r() only runs it when the fast reader below declines a file.
std::vector<R2RPath> parse_r2r_checked(std::string_view text, const std::string& source) {
  nlohmann::json doc = io::parse_json(text, source);
  if (!doc.is_array())
    throw DataError(source, "", "",
                    std::string("expected a list of R2R entries, got ") + json::type_name(doc));
  std::vector<R2RPath> out;
  out.reserve(doc.size());
  std::unordered_set<std::int64_t> seen;
  for (std::size_t n = 0; n < doc.size(); ++n) {
    const auto& entry = doc[n];
    json::Context ctx{source, "entry " + std::to_string(n)};
    if (!entry.is_object())
      throw DataError(source, ctx.record, "",
                      std::string("expected an object, got ") + json::type_name(entry));
    R2RPath p;
    auto id = json::get<nlohmann::json>(entry, "path_id", ctx, "an integer");
    if (!id.is_number_integer())
      throw DataError(source, ctx.record, "path_id",
                      std::string("expected an integer, got ") + json::type_name(id));
    p.path_id = id.get<std::int64_t>();
    ctx.record += " (path_id " + std::to_string(p.path_id) + ")";
    if (!seen.insert(p.path_id).second)
      throw DataError(source, ctx.record, "path_id", "duplicate path_id (must be unique)");
    p.scan = json::get<std::string>(entry, "scan", ctx, "a string");
    if (p.scan.empty()) throw DataError(source, ctx.record, "scan", "expected a non-empty scan id");
    p.path = string_list(entry, "path", ctx, true);
    p.heading = number_field(entry, "heading", ctx);
    p.has_distance = entry.contains("distance");
    if (p.has_distance) p.distance = number_field(entry, "distance", ctx);
    p.instructions = string_list(entry, "instructions", ctx, false);
    out.push_back(std::move(p));
  }
  return out;
}

// The fast reader's format (core/json_records.hpp): path_id (an integer, as get<int64_t>()),
// scan (non-empty), path (a non-empty list of viewpoints), heading, distance (numbers as
// get<double>()), instructions (strings); a duplicate path_id declines; other keys are skipped,
// as the checked reader does.
class R2RFormat {
 public:
  explicit R2RFormat(std::vector<R2RPath>& out) : out_(out) {}

  int field(const std::string& key) const {
    static const char* const names[] = {"path_id", "scan",     "path",
                                        "heading", "distance", "instructions"};
    return json::field_index(key, names);
  }
  unsigned required() const {
    return bit(kPathId) | bit(kScan) | bit(kPath) | bit(kHeading) | bit(kInstructions);
  }
  void begin_record() { out_.emplace_back(); }
  bool end_record(unsigned seen) {
    out_.back().has_distance = (seen & bit(kDistance)) != 0;
    return path_ids_.insert(out_.back().path_id).second;
  }

  bool string_value(int field, int depth, const std::string& value) {
    if (depth == 1) {
      strings_.push_back(value);
      return true;
    }
    if (field != kScan || value.empty()) return false;
    out_.back().scan = value;
    return true;
  }
  bool number_value(int field, int depth, double value, const std::int64_t* integer) {
    if (depth != 0) return false;
    if (field == kPathId) {
      if (!integer) return false;  // not an integer
      out_.back().path_id = *integer;
    } else if (field == kHeading) {
      out_.back().heading = value;
    } else if (field == kDistance) {
      out_.back().distance = value;
    } else {
      return false;
    }
    return true;
  }
  bool bool_value(int, int, bool) { return false; }
  bool open_list(int field, int depth) {
    if (depth != 0 || (field != kPath && field != kInstructions)) return false;
    strings_.clear();
    return true;
  }
  bool close_list(int field, int /*depth*/) {
    if (field == kPath && strings_.empty()) return false;
    (field == kPath ? out_.back().path : out_.back().instructions)
        .assign(std::make_move_iterator(strings_.begin()), std::make_move_iterator(strings_.end()));
    return true;
  }

 private:
  static constexpr int kPathId = 0, kScan = 1, kPath = 2, kHeading = 3, kDistance = 4,
                       kInstructions = 5;
  static constexpr unsigned bit(int field) { return 1u << field; }

  std::vector<R2RPath>& out_;
  std::unordered_set<std::int64_t> path_ids_;
  // The string list being read; kept across entries so that each list is allocated once, at
  // its final size.
  std::vector<std::string> strings_;
};

}  // namespace

std::vector<R2RPath> parse_r2r(std::string_view text, const std::string& source) {
  std::vector<R2RPath> out;
  R2RFormat format(out);
  if (json::read_records(text, format)) return out;
  return parse_r2r_checked(text, source);
}

std::vector<R2RPath> read_r2r(const std::string& path) {
  const io::FileBytes bytes(path);
  return parse_r2r(bytes.view(), path);
}

std::string write_r2r(const std::vector<R2RPath>& paths) {
  // Python 2 json.dump(indent=2): item separator ", " (so lines end in ", "), key separator ": ".
  std::string out;
  out.reserve(paths.size() * 900);
  if (paths.empty()) return "[]";
  out += "[\n";
  for (std::size_t n = 0; n < paths.size(); ++n) {
    const R2RPath& p = paths[n];
    out += "  {\n";
    if (p.has_distance) {
      out += "    \"distance\": " + pyjson::format_float(p.distance) + ", \n";
    }
    out += "    \"scan\": ";
    pyjson::append_string(out, p.scan);
    out += ", \n    \"path_id\": " + std::to_string(p.path_id) + ", \n    \"path\": ";
    auto write_list = [&out](const std::vector<std::string>& list) {
      if (list.empty()) {
        out += "[]";
        return;
      }
      out += "[\n";
      for (std::size_t i = 0; i < list.size(); ++i) {
        out += "      ";
        pyjson::append_string(out, list[i]);
        out += i + 1 < list.size() ? ", \n" : "\n";
      }
      out += "    ]";
    };
    write_list(p.path);
    out += ", \n    \"heading\": " + pyjson::format_float(p.heading) + ", \n    \"instructions\": ";
    write_list(p.instructions);
    out += "\n  }";
    out += n + 1 < paths.size() ? ", \n" : "\n";
  }
  out += "]";
  return out;
}

std::string make_instr_id(std::int64_t path_id, int instruction_index) {
  return std::to_string(path_id) + "_" + std::to_string(instruction_index);
}

std::vector<Episode> expand_episodes(const std::vector<R2RPath>& paths) {
  std::vector<Episode> out;
  std::size_t total = 0;
  for (const auto& p : paths) total += p.instructions.size();
  out.reserve(total);
  for (const auto& p : paths) {
    for (std::size_t k = 0; k < p.instructions.size(); ++k) {
      Episode e;
      e.instruction_index = static_cast<int>(k);
      e.instr_id = make_instr_id(p.path_id, e.instruction_index);
      e.path_id = p.path_id;
      e.scan = p.scan;
      e.path = p.path;
      e.heading = p.heading;
      e.instruction = p.instructions[k];
      out.push_back(std::move(e));
    }
  }
  return out;
}

std::vector<Episode> route_episodes(const std::vector<R2RPath>& paths, const std::string& suffix) {
  std::vector<Episode> out;
  out.reserve(paths.size());
  for (const auto& p : paths) {
    Episode e;
    e.instr_id = std::to_string(p.path_id) + "_" + suffix;
    e.path_id = p.path_id;
    e.scan = p.scan;
    e.path = p.path;
    e.heading = p.heading;
    out.push_back(std::move(e));
  }
  return out;
}

std::vector<Episode> expand_episodes(std::vector<R2RPath>&& paths) {
  std::vector<Episode> out;
  std::size_t total = 0;
  for (const auto& p : paths) total += p.instructions.size();
  out.reserve(total);
  for (auto& p : paths) {
    const std::size_t count = p.instructions.size();
    for (std::size_t k = 0; k < count; ++k) {
      const bool last = k + 1 == count;  // the last episode of a path takes its strings
      Episode e;
      e.instruction_index = static_cast<int>(k);
      e.instr_id = make_instr_id(p.path_id, e.instruction_index);
      e.path_id = p.path_id;
      e.scan = last ? std::move(p.scan) : p.scan;
      e.path = last ? std::move(p.path) : p.path;
      e.heading = p.heading;
      e.instruction = std::move(p.instructions[k]);
      out.push_back(std::move(e));
    }
  }
  return out;
}

std::string split_file(const std::string& dataset_dir, const std::string& split) {
  return dataset_dir + "/R2R_" + split + ".json";
}

}  // namespace vln::data
