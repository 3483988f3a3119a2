#include "vln/data/dataset.hpp"

#include <algorithm>
#include <filesystem>
#include <unordered_set>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"

namespace fs = std::filesystem;

namespace vln::data {

namespace {
std::string join_names(const std::vector<std::string>& names) {
  if (names.empty()) return "none";
  std::string out;
  for (const auto& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}
}  // namespace

Dataset::Dataset(std::string dir, std::string connectivity_dir)
    : dir_(std::move(dir)), connectivity_dir_(std::move(connectivity_dir)) {
  while (dir_.size() > 1 && dir_.back() == '/') dir_.pop_back();
  if (!fs::is_directory(dir_))
    throw DataError(dir_, "", "", "dataset directory does not exist (--data)");
  if (connectivity_dir_.empty()) {
    std::string inside = dir_ + "/connectivity";
    std::string sibling = (fs::path(dir_) / ".." / "connectivity").lexically_normal().string();
    connectivity_dir_ = fs::is_directory(inside) || !fs::is_directory(sibling) ? inside : sibling;
  }
}

std::string Dataset::split_path(const std::string& split) const {
  std::string direct = split_file(dir_, split);
  if (fs::is_regular_file(direct)) return direct;
  std::string nested = split_file(dir_ + "/r2r", split);
  if (fs::is_regular_file(nested)) return nested;
  throw DataError(direct, "", "",
                  "split '" + split + "' not found (also tried " + nested +
                      "); splits present: " + join_names(splits()));
}

bool Dataset::has_split(const std::string& split) const {
  return fs::is_regular_file(split_file(dir_, split)) ||
         fs::is_regular_file(split_file(dir_ + "/r2r", split));
}

std::vector<std::string> Dataset::splits() const {
  std::vector<std::string> out;
  for (const std::string& d : {dir_, dir_ + "/r2r"}) {
    std::error_code ec;
    if (!fs::is_directory(d, ec)) continue;
    for (const auto& entry : fs::directory_iterator(d, ec)) {
      std::string name = entry.path().filename().string();
      if (entry.is_regular_file() && name.size() > 9 && name.rfind("R2R_", 0) == 0 &&
          name.substr(name.size() - 5) == ".json")
        out.push_back(name.substr(4, name.size() - 9));
    }
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

std::vector<R2RPath> Dataset::load_split(const std::string& split) const {
  const std::string path = split_path(split);
  std::vector<R2RPath> paths = read_r2r(path);
  check_scans(paths, path);
  return paths;
}

void Dataset::check_scans(const std::vector<R2RPath>& paths, const std::string& source) const {
  const std::string scans_file = connectivity_dir_ + "/scans.txt";
  if (!fs::is_regular_file(scans_file)) return;  // the graph loader names the missing scans.txt
  const std::vector<std::string> listed = io::read_id_list(scans_file);
  const std::unordered_set<std::string> known(listed.begin(), listed.end());
  std::unordered_set<std::string> with_file;
  for (std::size_t n = 0; n < paths.size(); ++n) {
    const std::string& scan = paths[n].scan;
    if (with_file.count(scan) != 0) continue;
    const std::string record =
        "entry " + std::to_string(n) + " (path_id " + std::to_string(paths[n].path_id) + ")";
    if (known.count(scan) == 0)
      throw DataError(source, record, "scan",
                      "scan '" + scan + "' is not in " + scans_file + " (no connectivity)");
    const std::string graph = connectivity_dir_ + "/" + scan + "_connectivity.json";
    if (!fs::is_regular_file(graph))
      throw DataError(source, record, "scan",
                      "scan '" + scan + "' has no connectivity file (" + graph + " is missing)");
    with_file.insert(scan);
  }
}

std::vector<Episode> Dataset::load_episodes(const std::string& split) const {
  return expand_episodes(load_split(split));
}

std::vector<std::string> Dataset::feature_files() const {
  std::vector<std::string> out;
  std::error_code ec;
  std::string d = dir_ + "/features";
  if (!fs::is_directory(d, ec)) return out;
  for (const auto& entry : fs::directory_iterator(d, ec))
    if (entry.is_regular_file() && entry.path().extension() == ".tsv")
      out.push_back(entry.path().string());
  std::sort(out.begin(), out.end());
  return out;
}

std::string Dataset::feature_file(const std::string& name) const {
  std::string path = dir_ + "/features/" + name + ".tsv";
  if (fs::is_regular_file(path)) return path;
  std::vector<std::string> names;
  for (const auto& f : feature_files()) names.push_back(fs::path(f).stem().string());
  throw DataError(path, "", "",
                  "feature file '" + name + "' not found; present: " + join_names(names));
}

}  // namespace vln::data
