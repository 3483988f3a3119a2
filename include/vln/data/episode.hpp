// R2R episodes (reference digest section 2.1-2.2). One R2R record = one path with (normally)
// three instructions; each instruction is its own episode with instr_id "<path_id>_<k>".
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace vln::data {

/// One record of R2R_<split>.json.
struct R2RPath {
  std::int64_t path_id = 0;
  std::string scan;
  std::vector<std::string> path;          ///< viewpoint ids, start first, goal last (test: start)
  double heading = 0;                     ///< start heading, radians (start elevation is 0)
  double distance = 0;                    ///< metres, as stored (not used by the metrics)
  std::vector<std::string> instructions;  ///< normally 3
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

/// Read R2R_<split>.json; errors name the file, "entry N (path_id P)" and the field.
std::vector<R2RPath> read_r2r(const std::string& path);
/// Serialise in the R2R layout (keys: distance, scan, path_id, path, heading, instructions).
std::string write_r2r(const std::vector<R2RPath>& paths);
/// Expand paths into one episode per instruction, in file order.
std::vector<Episode> expand_episodes(const std::vector<R2RPath>& paths);
/// "<dataset_dir>/R2R_<split>.json"
std::string split_file(const std::string& dataset_dir, const std::string& split);

}  // namespace vln::data
