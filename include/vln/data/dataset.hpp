// A dataset directory (docs/DESIGN.md section 1):
//   <dir>/scans.txt, <dir>/connectivity/<scan>_connectivity.json, <dir>/R2R_<split>.json,
//   <dir>/features/<name>.tsv
// The real benchmark is laid out differently (../shared/data/r2r/R2R_*.json beside
// ../shared/data/connectivity/), so R2R files are also looked up in <dir>/r2r/, and the
// connectivity directory is, unless given explicitly: <dir>/connectivity, else
// <dir>/../connectivity (the sibling of an r2r/ folder).
#pragma once

#include <string>
#include <vector>

#include "vln/data/episode.hpp"

namespace vln::data {

class Dataset {
 public:
  /// dir: the dataset (or R2R) directory; connectivity_dir: "" = resolve as described above.
  /// Nothing is read yet; a missing `dir` -> DataError naming it.
  explicit Dataset(std::string dir, std::string connectivity_dir = "");

  const std::string& dir() const { return dir_; }
  /// The resolved connectivity directory (may not exist; NavGraphSet reports that).
  const std::string& connectivity_dir() const { return connectivity_dir_; }

  /// Path of R2R_<split>.json: <dir>/R2R_<split>.json, else <dir>/r2r/R2R_<split>.json.
  /// Neither present -> DataError listing both paths and the splits that do exist.
  std::string split_path(const std::string& split) const;
  bool has_split(const std::string& split) const;
  /// Splits with an R2R_<split>.json in either location, sorted.
  std::vector<std::string> splits() const;
  /// The split's entries; an entry whose scan is not in <connectivity>/scans.txt or has no
  /// <scan>_connectivity.json -> DataError naming the R2R file, the entry (path_id) and 'scan'
  /// (checked only when scans.txt exists; the graph loader reports a missing one).
  std::vector<R2RPath> load_split(const std::string& split) const;
  std::vector<Episode> load_episodes(const std::string& split) const;

  /// <dir>/features/*.tsv, sorted by name.
  std::vector<std::string> feature_files() const;
  /// <dir>/features/<name>.tsv (name without ".tsv"); missing -> DataError listing those present.
  std::string feature_file(const std::string& name) const;

 private:
  void check_scans(const std::vector<R2RPath>& paths, const std::string& source) const;
  std::string dir_, connectivity_dir_;
};

}  // namespace vln::data
