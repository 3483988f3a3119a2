#include "vln/data/episode.hpp"

#include <iterator>
#include <nlohmann/json.hpp>
#include <unordered_set>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/json.hpp"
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

// Fast reader: nlohmann SAX events straight into R2RPaths, no DOM. It accepts only files the
// checked reader accepts and gives the same values (path_id as get<int64_t>(), numbers as
// get<double>() convert them); on anything else - malformed JSON, a wrong type, a missing or
// repeated key, an empty scan or path, a duplicate path_id - it stops (a handler returns false)
// and the caller falls back to the checked reader for the exact error. Unknown keys are skipped.
// Strings are copied out of the lexer's token buffer rather than moved: the buffer then keeps its
// capacity for the next token, which costs fewer allocations than regrowing it every time.
class R2RSax {
 public:
  explicit R2RSax(std::vector<R2RPath>& out) : out_(out) {}

  bool complete() const { return state_ == State::kDone; }

  bool null() { return skip_scalar(); }
  bool boolean(bool /*value*/) { return skip_scalar(); }
  bool number_integer(std::int64_t value) { return integer(value, static_cast<double>(value)); }
  // get<int64_t>() casts an unsigned path_id; get<double>() converts the unsigned value itself.
  bool number_unsigned(std::uint64_t value) {
    return integer(static_cast<std::int64_t>(value), static_cast<double>(value));
  }
  bool number_float(double value, const std::string& /*text*/) {
    if (state_ != State::kValue) return skip_scalar();
    if (field_ == kPathId) return false;  // not an integer
    return real(value);
  }
  bool binary(nlohmann::json::binary_t& /*value*/) { return false; }
  bool parse_error(std::size_t /*byte*/, const std::string& /*token*/,
                   const nlohmann::json::exception& /*error*/) {
    return false;
  }

  bool string(std::string& value) {
    if (state_ == State::kStrings) {
      strings_.push_back(value);
      return true;
    }
    if (state_ != State::kValue) return skip_scalar();
    if (field_ != kScan || value.empty()) return false;
    out_.back().scan = value;
    state_ = State::kEntry;
    return true;
  }

  bool start_object(std::size_t /*elements*/) {
    if (skip_.active()) return skip_open();
    switch (state_) {
      case State::kList:
        out_.emplace_back();
        seen_ = 0;
        state_ = State::kEntry;
        return true;
      default: return false;
    }
  }

  bool key(std::string& name) {
    if (skip_.active()) return true;
    if (state_ != State::kEntry) return false;
    unsigned field = 0;
    if (name == "path_id") {
      field = kPathId;
    } else if (name == "scan") {
      field = kScan;
    } else if (name == "path") {
      field = kPath;
    } else if (name == "heading") {
      field = kHeading;
    } else if (name == "distance") {
      field = kDistance;
    } else if (name == "instructions") {
      field = kInstructions;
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
    constexpr unsigned required = kPathId | kScan | kPath | kHeading | kInstructions;
    if (state_ != State::kEntry || (seen_ & required) != required) return false;
    R2RPath& p = out_.back();
    p.has_distance = (seen_ & kDistance) != 0;
    if (!path_ids_.insert(p.path_id).second) return false;
    state_ = State::kList;
    return true;
  }

  bool start_array(std::size_t /*elements*/) {
    if (skip_.active()) return skip_open();
    switch (state_) {
      case State::kStart: state_ = State::kList; return true;
      case State::kValue:
        if (field_ != kPath && field_ != kInstructions) return false;
        strings_.clear();
        state_ = State::kStrings;
        return true;
      default: return false;
    }
  }

  bool end_array() {
    if (skip_.active()) return skip_close();
    switch (state_) {
      case State::kList: state_ = State::kDone; return true;
      case State::kStrings:
        if (field_ == kPath && strings_.empty()) return false;
        (field_ == kPath ? out_.back().path : out_.back().instructions)
            .assign(std::make_move_iterator(strings_.begin()),
                    std::make_move_iterator(strings_.end()));
        state_ = State::kEntry;
        return true;
      default: return false;
    }
  }

 private:
  enum class State {
    kStart,    // before the top-level list
    kList,     // in the list, between entries
    kEntry,    // in an entry object, between keys
    kValue,    // the value of field_ comes next
    kStrings,  // inside the string list of field_ (path or instructions)
    kDone,     // the top-level list has ended
  };
  // Keys of an entry, as bits of seen_.
  static constexpr unsigned kPathId = 1, kScan = 2, kPath = 4, kHeading = 8, kDistance = 16,
                            kInstructions = 32;

  // An integer token, as get<int64_t>() (for path_id) and get<double>() (otherwise) read it.
  bool integer(std::int64_t as_integer, double as_double) {
    if (state_ != State::kValue) return skip_scalar();
    if (field_ != kPathId) return real(as_double);
    out_.back().path_id = as_integer;
    state_ = State::kEntry;
    return true;
  }
  bool real(double value) {
    if (field_ == kHeading) {
      out_.back().heading = value;
    } else if (field_ == kDistance) {
      out_.back().distance = value;
    } else {
      return false;
    }
    state_ = State::kEntry;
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

  std::vector<R2RPath>& out_;
  std::unordered_set<std::int64_t> path_ids_;
  State state_ = State::kStart;
  unsigned field_ = 0;  // the key whose value is being read
  unsigned seen_ = 0;   // keys met so far in the current entry
  json::SkippedValue skip_;
  // The string list being read; kept across entries so that each list is allocated once, at
  // its final size.
  std::vector<std::string> strings_;
};

}  // namespace

std::vector<R2RPath> parse_r2r(std::string_view text, const std::string& source) {
  std::vector<R2RPath> out;
  R2RSax sax(out);
  if (nlohmann::json::sax_parse(text.begin(), text.end(), &sax) && sax.complete()) return out;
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
