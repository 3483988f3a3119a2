#include "vln/data/generated_instructions.hpp"

#include <algorithm>
#include <charconv>
#include <nlohmann/json.hpp>
#include <optional>
#include <unordered_map>
#include <unordered_set>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/json.hpp"
#include "vln/data/pyjson.hpp"

namespace vln::data {

namespace {

std::vector<std::string> word_list(const nlohmann::json& entry, const json::Context& ctx) {
  const auto words = json::get<nlohmann::json>(entry, "words", ctx, "a list of strings");
  if (!words.is_array())
    throw DataError(ctx.file, ctx.record, "words",
                    std::string("expected a list of strings, got ") + json::type_name(words));
  std::vector<std::string> out;
  out.reserve(words.size());
  for (std::size_t i = 0; i < words.size(); ++i) {
    if (!words[i].is_string())
      throw DataError(ctx.file, ctx.record, "words[" + std::to_string(i) + "]",
                      std::string("expected a string, got ") + json::type_name(words[i]));
    out.push_back(words[i].get<std::string>());
  }
  return out;
}

template <class Int>
bool parse_whole(std::string_view text, Int& value) {
  if (text.empty()) return false;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  return ec == std::errc() && ptr == end;
}

struct InstrId {
  std::int64_t path_id = 0;
  int index = 0;
};

// "<path_id>_<k>" exactly as make_instr_id writes it (k >= 0).
std::optional<InstrId> parse_instr_id(const std::string& id) {
  const auto sep = id.rfind('_');
  if (sep == std::string::npos) return std::nullopt;
  InstrId out;
  const std::string_view view(id);
  if (!parse_whole(view.substr(0, sep), out.path_id) ||
      !parse_whole(view.substr(sep + 1), out.index) || out.index < 0)
    return std::nullopt;
  if (make_instr_id(out.path_id, out.index) != id) return std::nullopt;  // "+1_0", "1_00"
  return out;
}

std::string join_words(const std::vector<std::string>& words) {
  std::string out;
  for (const std::string& w : words) {
    if (!out.empty()) out += ' ';
    out += w;
  }
  return out;
}

}  // namespace

GeneratedInstructions parse_generated_instructions(std::string_view text,
                                                   const std::string& source) {
  const nlohmann::json doc = io::parse_json(text, source);
  if (!doc.is_object())
    throw DataError(source, "", "",
                    std::string("expected a JSON object {\"<instr_id>\": {\"words\": [...]}, "
                                "...}, got ") +
                        json::type_name(doc));
  GeneratedInstructions out;
  out.reserve(doc.size());
  for (const auto& [instr_id, entry] : doc.items()) {
    const json::Context ctx{source, "instr_id " + instr_id};
    if (!entry.is_object())
      throw DataError(
          source, ctx.record, "",
          std::string("expected an object {\"words\": [...]}, got ") + json::type_name(entry));
    out.push_back({instr_id, word_list(entry, ctx)});
  }
  return out;
}

GeneratedInstructions read_generated_instructions(const std::string& path) {
  const io::FileBytes bytes(path);
  return parse_generated_instructions(bytes.view(), path);
}

std::string write_generated_instructions(const GeneratedInstructions& generated) {
  std::unordered_set<std::string> seen;
  std::string out = "{";
  for (std::size_t n = 0; n < generated.size(); ++n) {
    const GeneratedInstruction& g = generated[n];
    VLN_CHECK(seen.insert(g.instr_id).second, "duplicate instr_id " << g.instr_id);
    if (n > 0) out += ", ";
    pyjson::append_string(out, g.instr_id);
    out += ": {\"words\": [";
    for (std::size_t i = 0; i < g.words.size(); ++i) {
      if (i > 0) out += ", ";
      pyjson::append_string(out, g.words[i]);
    }
    out += "]}";
  }
  out += "}";
  return out;
}

void save_generated_instructions(const std::string& path, const GeneratedInstructions& generated) {
  io::write_file_atomic(path, write_generated_instructions(generated));
}

std::vector<SplitPath> split_paths(const std::vector<Episode>& episodes) {
  std::vector<SplitPath> out;
  std::unordered_map<std::int64_t, std::size_t> slot;
  for (const Episode& e : episodes) {
    auto [it, added] = slot.emplace(e.path_id, out.size());
    if (added) out.push_back({e.path_id, 0});
    ++out[it->second].instructions;
  }
  return out;
}

std::vector<SplitPath> split_paths(const std::vector<R2RPath>& paths) {
  std::vector<SplitPath> out;
  out.reserve(paths.size());
  for (const R2RPath& p : paths)
    out.push_back({p.path_id, static_cast<int>(p.instructions.size())});
  return out;
}

std::vector<std::vector<std::string>> hypotheses_per_path(const GeneratedInstructions& generated,
                                                          const std::vector<SplitPath>& paths,
                                                          const std::string& source,
                                                          const std::string& split_name) {
  std::unordered_map<std::int64_t, std::size_t> slot;
  for (std::size_t i = 0; i < paths.size(); ++i) slot.emplace(paths[i].path_id, i);
  std::vector<std::vector<std::string>> out(paths.size());
  std::vector<const std::string*> given_by(paths.size(), nullptr);  // first instr_id per path
  for (const GeneratedInstruction& g : generated) {
    const std::string record = "instr_id " + g.instr_id;
    const auto id = parse_instr_id(g.instr_id);
    if (!id)
      throw DataError(source, record, "",
                      "expected an instr_id \"<path_id>_<k>\" (integers, k >= 0)");
    const auto it = slot.find(id->path_id);
    if (it == slot.end())
      throw DataError(source, record, "",
                      "path_id " + std::to_string(id->path_id) + " is not a path of " + split_name);
    const std::size_t i = it->second;
    const int ids = std::max(paths[i].instructions, 1);  // an augmentation path has "<id>_0"
    if (id->index >= ids)
      throw DataError(source, record, "",
                      "not an instr_id of " + split_name + ": path " + std::to_string(id->path_id) +
                          " has " + std::to_string(ids) + " instr_id(s), " +
                          make_instr_id(id->path_id, 0) + ".." +
                          make_instr_id(id->path_id, ids - 1));
    if (given_by[i] == nullptr) {
      given_by[i] = &g.instr_id;
      out[i] = g.words;
    } else if (out[i] != g.words) {
      throw DataError(source, record, "words",
                      "differ from those of instr_id " + *given_by[i] +
                          " of the same path (a speaker gives one instruction per path)");
    }
  }
  for (std::size_t i = 0; i < paths.size(); ++i)
    if (given_by[i] == nullptr)
      throw DataError(source, "path_id " + std::to_string(paths[i].path_id), "",
                      "no generated instruction for this path of " + split_name +
                          " (expected an entry \"" + make_instr_id(paths[i].path_id, 0) + "\")");
  return out;
}

std::vector<R2RPath> with_generated_instructions(const std::vector<R2RPath>& split,
                                                 const GeneratedInstructions& generated,
                                                 const std::string& source,
                                                 const std::string& split_name) {
  const auto hypotheses = hypotheses_per_path(generated, split_paths(split), source, split_name);
  std::vector<R2RPath> out = split;
  for (std::size_t i = 0; i < out.size(); ++i) out[i].instructions = {join_words(hypotheses[i])};
  return out;
}

void save_generated_as_r2r(const std::string& path, const std::vector<R2RPath>& split,
                           const GeneratedInstructions& generated, const std::string& source,
                           const std::string& split_name) {
  io::write_file_atomic(
      path, write_r2r(with_generated_instructions(split, generated, source, split_name)));
}

}  // namespace vln::data
