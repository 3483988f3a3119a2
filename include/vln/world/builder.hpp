// The synthetic world builder: houses from a seed -> navigation graphs, panoramas, features,
// instructions -> a dataset directory in the community's formats (docs/DESIGN.md sections 1, 6):
//   scans.txt, connectivity/<scan>_connectivity.json, R2R_{train,val_seen,val_unseen,test}.json,
//   features/<feature_name>.tsv (+ .cache), world.json (preset, seed, counts),
//   R2R_aug_paths.json (augmentation paths on the train scans, no instructions),
//   scenes/<scan>/scene.json, scenes/<scan>/map.png, scenes/<scan>/pano_<viewpoint>.png
// Output is byte-identical for the same config (the feature cache records the TSV's mtime, so
// it is the one file that differs between runs). Unlike R2R's published test split, our test
// paths keep their full path so that they can be scored locally.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "vln/world/features.hpp"
#include "vln/world/house.hpp"
#include "vln/world/instructions.hpp"
#include "vln/world/navigation.hpp"
#include "vln/world/render.hpp"

namespace vln::world {

struct WorldConfig {
  std::string preset = "tiny";  ///< name recorded in world.json
  std::uint64_t seed = 1;
  int train_scans = 4;  ///< scans of train and val_seen
  int val_unseen_scans = 1;
  int test_scans = 1;
  int train_paths = 48;  ///< totals over all scans of the split
  int val_seen_paths = 12;
  int val_unseen_paths = 10;
  int test_paths = 10;
  int instructions_per_path = 3;
  /// R2R_aug_paths.json holds about aug_paths_factor * train_paths paths (fewer where a scan has
  /// too few distinct pairs left); 0 = no file. They are not part of any split.
  int aug_paths_factor = 4;
  HouseConfig house;
  NavConfig nav;
  PathConstraints paths;
  CameraConfig camera;  ///< feature renders (small)
  FeatureConfig features;
  InstructionConfig instructions;
  std::string feature_name = "synthetic";  ///< features/<name>.tsv
  int preview_panoramas = 2;               ///< panorama PNGs per scan
  int preview_width = 512;                 ///< equirectangular preview width (height = width / 2)
  double map_pixels_per_metre = 40;
  int threads = 0;  ///< 0 = default_num_threads()
  bool progress = true;
};

/// Augmentation paths for a speaker to describe (reference digest 5.4: R2R's
/// R2R_data_augmentation_paths.json): shortest paths between sampled viewpoint pairs of the
/// train scans, drawn as the train split's paths are (the same PathConstraints and sampler, so
/// the same length distribution), never a (start, goal) pair of train or val_seen, path_ids
/// after every split's, "instructions": [] (R2R format; data::read_r2r reads it, and a
/// data::Dataset as split kAugPathsSplit). Drawn from an RNG stream of their own, so the other
/// files are the same bytes with and without them.
inline constexpr const char* kAugPathsSplit = "aug_paths";
inline constexpr const char* kAugPathsFile = "R2R_aug_paths.json";

/// "tiny" (6 small scans, seconds), "small" (20 scans, quickstart), "r2r" (90 scans shaped like
/// R2R: 61/11/18 scans, 4675/340/783/1391 paths), "r2r_terse" (r2r's houses, graphs, paths and
/// features; instructions that name turns and use words as sparingly as R2R's), "r2r_styled"
/// (r2r's houses, graphs, paths and instructions; lighting per house and spatial features),
/// "r2r_variants" (r2r_styled, and every object of every house a look of its own).
/// Unknown name -> DataError naming "--preset".
/// Augmentation paths: 4x train (tiny, small), 3x train (r2r: 14,025 paths, 5.7 MB).
WorldConfig preset_config(const std::string& name, std::uint64_t seed);
std::vector<std::string> preset_names();

struct BuildSummary {
  std::size_t scans = 0, viewpoints = 0, rays = 0;
  std::size_t train_paths = 0, val_seen_paths = 0, val_unseen_paths = 0, test_paths = 0;
  std::size_t aug_paths = 0;  ///< in R2R_aug_paths.json
  double seconds = 0;
};

/// Builds the world into `out_dir` (created if needed; unwritable -> DataError naming it).
BuildSummary build_world(const WorldConfig& config, const std::string& out_dir);

/// Deterministic scan id (11 characters, like Matterport's) of scan `index` for `seed`.
std::string scan_id(std::uint64_t seed, std::size_t index);
/// Per-scan seed derived from (seed, scan index).
std::uint64_t scan_seed(std::uint64_t seed, std::size_t index);

// ---- Statistics (vln_world stats) ------------------------------------------------------------
struct GraphStats {
  std::size_t scans = 0, viewpoints = 0, edges = 0, connected_scans = 0;
  double viewpoints_mean = 0, viewpoints_min = 0, viewpoints_max = 0;
  double degree_mean = 0, edge_length_mean = 0;
  /// Pairs of a viewpoint's neighbours whose directions (from it, in the horizontal plane) lie
  /// within 10 degrees of each other, per viewpoint: one behind the other. The low-level
  /// teacher's `forward` (navigable index 1) takes the nearer one, so they make it detour.
  double aligned_neighbor_pairs = 0;
};
struct EpisodeStats {
  std::size_t paths = 0, instructions = 0, vocabulary = 0;
  double edges_mean = 0, edges_min = 0, edges_max = 0;
  double metres_mean = 0, metres_min = 0, metres_max = 0;
  double words_mean = 0;
};
/// Over the included viewpoints of every scan in `connectivity_dir` (scans.txt + JSON files).
GraphStats graph_stats(const std::string& connectivity_dir);
/// Over the given R2R files (paths with a single viewpoint, like R2R's test, are skipped for
/// edges/metres); vocabulary = distinct lower-case words.
EpisodeStats episode_stats(const std::string& connectivity_dir,
                           const std::vector<std::string>& r2r_files);
/// A comparison table: ours vs (optionally) the reference.
std::string format_stats(const GraphStats& ours,
                         const std::vector<std::pair<std::string, EpisodeStats>>& ours_splits,
                         const std::optional<GraphStats>& real,
                         const std::vector<std::pair<std::string, EpisodeStats>>& real_splits);

}  // namespace vln::world
