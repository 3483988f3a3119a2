// R2R episodes (reference digest section 2.1-2.2). One R2R record = one path with (normally)
// three instructions; each instruction is its own episode with instr_id "<path_id>_<k>".
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace vln::data {

/// One record of R2R_<split>.json.
struct R2RPath {
  std::int64_t path_id = 0;
  std::string scan;
  std::vector<std::string> path;          ///< viewpoint ids, start first, goal last (test: start)
  double heading = 0;                     ///< start heading, radians (start elevation is 0)
  double distance = 0;                    ///< metres, as stored (not used by the metrics)
  bool has_distance = true;               ///< false when the record has no "distance" (test)
  std::vector<std::string> instructions;  ///< normally 3 (14 train paths and 1 val_seen have 4)
};

/// One instruction-following episode.
struct Episode {
  std::string instr_id;  ///< "<path_id>_<k>"
  std::int64_t path_id = 0;
  int instruction_index = 0;
  std::string scan;
  std::vector<std::string> path;
  double heading = 0;
  std::string instruction;
};

/// Read R2R_<split>.json; errors name the file, "entry N (path_id P)" (N 0-based) and the field.
/// Checks: top level is a list; every entry is an object with path_id (integer, unique in the
/// file), scan (string), path (non-empty list of strings), heading (number), instructions (list
/// of strings) and, if present, distance (number). Unknown keys are ignored.
std::vector<R2RPath> read_r2r(const std::string& path);
/// Same, from JSON text; `source` is the name used in errors.
std::vector<R2RPath> parse_r2r(std::string_view text, const std::string& source);
/// Serialise in the R2R layout (keys: distance, scan, path_id, path, heading, instructions),
/// byte-identical to the distributed files: Python json.dump(indent=2) with ", " / ": "
/// separators, ASCII-only strings, Python float repr, no trailing newline.
std::string write_r2r(const std::vector<R2RPath>& paths);
/// Expand paths into one episode per instruction, in file order (k = 0-based index).
std::vector<Episode> expand_episodes(const std::vector<R2RPath>& paths);
/// Same, taking the paths' strings instead of copying them (for a temporary, e.g. a split just
/// read); `paths` is left valid but unspecified.
std::vector<Episode> expand_episodes(std::vector<R2RPath>&& paths);
/// One episode per path without an instruction (what a speaker describes), instr_id
/// "<path_id>_<suffix>".
std::vector<Episode> route_episodes(const std::vector<R2RPath>& paths, const std::string& suffix);
/// "<dataset_dir>/R2R_<split>.json"
std::string split_file(const std::string& dataset_dir, const std::string& split);
/// "<path_id>_<k>"
std::string make_instr_id(std::int64_t path_id, int instruction_index);

}  // namespace vln::data
