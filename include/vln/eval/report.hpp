// Human-readable and JSON renderings of an EvalReport.
#pragma once

#include <string>

#include "vln/eval/metrics.hpp"

namespace vln::eval {

/// Table of NE, OSR, SR, SPL, TL, steps, nDTW, SDTW, CLS (rates as fractions, metres for
/// NE/TL), preceded by a header line naming the split, the number of episodes and the
/// instruction rule (with the number of instructions it leaves out).
std::string format_table(const EvalReport& report);

/// JSON: {"split", "episodes", "extra_ids", "duplicate_ids", "instructions" ("official": ids
/// <path_id>_0..2, or "all"), "unscored_instructions", "summary": {nav_error,
/// oracle_error, steps, lengths, success_rate, oracle_rate, spl, ndtw, sdtw, cls},
/// "per_episode": [{instr_id, scan, nav_error, oracle_error, trajectory_length,
/// shortest_length, steps, success, oracle_success, spl, ndtw, sdtw, cls}, ...]} (numbers in
/// shortest round-trip form, indent 2). per_episode is left out when include_episodes is false.
std::string format_json(const EvalReport& report, bool include_episodes = true);

}  // namespace vln::eval
