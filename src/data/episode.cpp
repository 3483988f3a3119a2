#include "vln/data/episode.hpp"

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

}  // namespace

std::vector<R2RPath> parse_r2r(const std::string& text, const std::string& source) {
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    std::size_t byte = e.byte > 0 ? e.byte - 1 : 0, line = 1, col = 1;
    for (std::size_t i = 0; i < byte && i < text.size(); ++i) {
      if (text[i] == '\n') {
        ++line;
        col = 1;
      } else {
        ++col;
      }
    }
    throw DataError(source, "line " + std::to_string(line) + " column " + std::to_string(col),
                    "", "malformed JSON");
  }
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

std::vector<R2RPath> read_r2r(const std::string& path) { return parse_r2r(io::read_file(path), path); }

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

std::string split_file(const std::string& dataset_dir, const std::string& split) {
  return dataset_dir + "/R2R_" + split + ".json";
}

}  // namespace vln::data
