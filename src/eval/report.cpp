#include "vln/eval/report.hpp"

#include <cstdio>
#include <nlohmann/json.hpp>

namespace vln::eval {

std::string format_table(const EvalReport& report) {
  const Summary& s = report.summary;
  std::string out = report.split + ": " + std::to_string(s.episodes) + " episodes (" +
                    instruction_rule_text(report.instructions);
  if (report.unscored_instructions > 0)
    out += "; " + std::to_string(report.unscored_instructions) + " other instruction(s) not scored";
  out += ")\n";
  char line[128];
  auto row = [&](const char* name, double value, const char* what) {
    std::snprintf(line, sizeof(line), "  %-6s %9.4f  %s\n", name, value, what);
    out += line;
  };
  row("NE", s.nav_error, "navigation error (m)");
  row("OSR", s.oracle_rate, "oracle success rate");
  row("SR", s.success_rate, "success rate (NE < 3 m)");
  row("SPL", s.spl, "success weighted by path length");
  row("TL", s.trajectory_length, "trajectory length (m)");
  row("steps", s.steps, "trajectory entries - 1");
  row("nDTW", s.ndtw, "normalized dynamic time warping");
  row("SDTW", s.sdtw, "success weighted nDTW");
  row("CLS", s.cls, "coverage weighted by length score");
  return out;
}

std::string format_json(const EvalReport& report, bool include_episodes) {
  const Summary& s = report.summary;
  nlohmann::ordered_json j;
  j["split"] = report.split;
  j["episodes"] = s.episodes;
  j["extra_ids"] = report.extra_ids;
  j["duplicate_ids"] = report.duplicate_ids;
  j["instructions"] = instruction_rule_key(report.instructions);
  j["unscored_instructions"] = report.unscored_instructions;
  j["summary"] = {{"nav_error", s.nav_error},
                  {"oracle_error", s.oracle_error},
                  {"steps", s.steps},
                  {"lengths", s.trajectory_length},
                  {"success_rate", s.success_rate},
                  {"oracle_rate", s.oracle_rate},
                  {"spl", s.spl},
                  {"ndtw", s.ndtw},
                  {"sdtw", s.sdtw},
                  {"cls", s.cls}};
  if (include_episodes) {
    auto& list = j["per_episode"] = nlohmann::ordered_json::array();
    for (const auto& e : report.episodes)
      list.push_back({{"instr_id", e.instr_id},
                      {"scan", e.scan},
                      {"nav_error", e.nav_error},
                      {"oracle_error", e.oracle_error},
                      {"trajectory_length", e.trajectory_length},
                      {"shortest_length", e.shortest_length},
                      {"steps", e.steps},
                      {"success", e.success},
                      {"oracle_success", e.oracle_success},
                      {"spl", e.spl},
                      {"ndtw", e.ndtw},
                      {"sdtw", e.sdtw},
                      {"cls", e.cls}});
  }
  return j.dump(2) + "\n";
}

}  // namespace vln::eval
