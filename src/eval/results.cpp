#include "vln/eval/results.hpp"

#include <nlohmann/json.hpp>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/json.hpp"
#include "vln/data/pyjson.hpp"

namespace vln::eval {

std::vector<AgentResult> parse_results(const std::string& text, const std::string& source) {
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
    throw DataError(source, "line " + std::to_string(line) + " column " + std::to_string(col), "",
                    "malformed JSON");
  }
  if (!doc.is_array())
    throw DataError(source, "", "",
                    std::string("expected a list of {\"instr_id\", \"trajectory\"} entries, got ") +
                        json::type_name(doc));
  std::vector<AgentResult> out;
  out.reserve(doc.size());
  for (std::size_t n = 0; n < doc.size(); ++n) {
    const auto& entry = doc[n];
    std::string record = "entry " + std::to_string(n);
    if (!entry.is_object())
      throw DataError(source, record, "", std::string("expected an object, got ") + json::type_name(entry));
    AgentResult r;
    r.instr_id = json::get<std::string>(entry, "instr_id", {source, record}, "a string \"<path_id>_<k>\"");
    record += " (instr_id " + r.instr_id + ")";
    auto traj = json::get<nlohmann::json>(entry, "trajectory", {source, record},
                                          "a list of [viewpoint, heading, elevation]");
    if (!traj.is_array())
      throw DataError(source, record, "trajectory",
                      std::string("expected a list of [viewpoint, heading, elevation], got ") +
                          json::type_name(traj));
    if (traj.empty())
      throw DataError(source, record, "trajectory", "empty (must start with the start viewpoint)");
    r.trajectory.reserve(traj.size());
    for (std::size_t k = 0; k < traj.size(); ++k) {
      const auto& point = traj[k];
      std::string field = "trajectory[" + std::to_string(k) + "]";
      if (!point.is_array() || point.size() != 3)
        throw DataError(source, record, field,
                        std::string("expected [viewpoint, heading, elevation], got ") +
                            (point.is_array() ? "a list of " + std::to_string(point.size())
                                              : std::string(json::type_name(point))));
      if (!point[0].is_string())
        throw DataError(source, record, field + "[0]",
                        std::string("expected a viewpoint id string, got ") + json::type_name(point[0]));
      for (int c = 1; c < 3; ++c)
        if (!point[static_cast<std::size_t>(c)].is_number())
          throw DataError(source, record, field + "[" + std::to_string(c) + "]",
                          std::string("expected a number (radians), got ") +
                              json::type_name(point[static_cast<std::size_t>(c)]));
      r.trajectory.push_back({point[0].get<std::string>(), point[1].get<double>(), point[2].get<double>()});
    }
    out.push_back(std::move(r));
  }
  return out;
}

std::vector<AgentResult> read_results(const std::string& path) {
  return parse_results(io::read_file(path), path);
}

std::string write_results(const std::vector<AgentResult>& results) {
  std::string out = "[";
  for (std::size_t n = 0; n < results.size(); ++n) {
    if (n > 0) out += ", ";
    out += "{\"instr_id\": ";
    data::pyjson::append_string(out, results[n].instr_id);
    out += ", \"trajectory\": [";
    const auto& traj = results[n].trajectory;
    for (std::size_t k = 0; k < traj.size(); ++k) {
      if (k > 0) out += ", ";
      out += '[';
      data::pyjson::append_string(out, traj[k].viewpoint);
      out += ", " + data::pyjson::format_float(traj[k].heading) + ", " +
             data::pyjson::format_float(traj[k].elevation) + "]";
    }
    out += "]}";
  }
  out += "]";
  return out;
}

}  // namespace vln::eval
