// Navigation graphs in MatterSim's connectivity format (reference digest section 1.1).
//
// A ScanGraph holds one scan's panoramas as flat arrays (index = position in the connectivity
// file's record array, MatterSim's `ix`), an id -> index hash map (O(1) look-up), and the
// adjacency exactly as the R2R tasks build it: an undirected edge (i, j) whenever both ends are
// `included` and unobstructed[i][j] is set, weighted by the 3-D Euclidean distance of the pose
// translations (either direction makes the edge, as networkx's add_edge; the simulator reads
// each record's own unobstructed list instead, directed like MatterSim; asymmetric pairs and
// self-loops get one warning per file, see docs/DESIGN.md section 3). Positions are kept in both
// float32 (what MatterSim's C++ simulator computes with) and float64 (what the official Python
// evaluation computes with).
//
// Shortest-path distances/paths (Dijkstra, Boost.Graph) are computed lazily, one source row at
// a time on first use (all pairs on request); a NavGraphSet loads each scan's file lazily too.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

namespace vln::graph {

/// One record of <scan>_connectivity.json.
struct Panorama {
  std::string image_id;            ///< viewpoint id (32 hex chars on Matterport3D)
  std::array<double, 16> pose{};   ///< row-major 4x4 camera-to-world, z-up, metres; finite
                                   ///< and within float32 range (MatterSim reads floats)
  bool included = true;            ///< false for duplicate panoramas
  std::vector<bool> visible;       ///< per record: line of sight (unused by the simulator)
  std::vector<bool> unobstructed;  ///< per record: navigable edge
  std::optional<double> height;    ///< camera height above floor (m), if the file has it
};

struct Position {
  double x = 0, y = 0, z = 0;
};
struct PositionF {
  float x = 0, y = 0, z = 0;
};

/// Edge weight exactly as R2R's Python utils.distance computes it:
/// ((dx)**2 + (dy)**2 + (dz)**2)**0.5 with C pow (CPython's float **), bit for bit.
double r2r_distance(const Position& a, const Position& b);

class ScanGraph {
 public:
  /// Builds adjacency from the records; `source` (a path) is used in error messages. A pose
  /// element that is not finite or beyond float32 range -> DataError naming the image_id.
  ScanGraph(std::string scan_id, std::vector<Panorama> panoramas, std::string source = "");
  ~ScanGraph();
  ScanGraph(ScanGraph&&) noexcept;
  ScanGraph& operator=(ScanGraph&&) noexcept;

  const std::string& scan_id() const { return scan_id_; }
  std::size_t size() const { return panoramas_.size(); }
  const Panorama& panorama(std::size_t ix) const { return panoramas_[ix]; }
  const std::vector<Panorama>& panoramas() const { return panoramas_; }
  const std::string& id(std::size_t ix) const { return panoramas_[ix].image_id; }

  /// Index of a viewpoint id, or nullopt if unknown. O(1).
  std::optional<std::size_t> index(const std::string& viewpoint_id) const;
  /// Index of a viewpoint id; unknown -> vln::DataError naming the scan and id.
  std::size_t index_or_throw(const std::string& viewpoint_id) const;

  const Position& position(std::size_t ix) const { return positions_[ix]; }
  const PositionF& position_f(std::size_t ix) const { return positions_f_[ix]; }
  bool included(std::size_t ix) const { return panoramas_[ix].included; }

  /// Neighbours of ix in record order (both ends included, unobstructed, j != ix).
  const std::vector<std::uint32_t>& neighbors(std::size_t ix) const { return adjacency_[ix]; }
  bool adjacent(std::size_t a, std::size_t b) const;
  /// Edge weight = r2r_distance of the two float64 translations.
  double edge_length(std::size_t a, std::size_t b) const;
  std::size_t edge_count() const;  ///< undirected edges

  /// Shortest-path distance (m) as Dijkstra from `from` sums it (the official evaluation's
  /// distances[from][to]); +inf if unreachable. Computes the source's row on first use.
  double distance(std::size_t from, std::size_t to) const;
  /// Distances (m) from `source` to every panorama index; +inf where unreachable. Each row is
  /// computed lazily (single-source Dijkstra, Boost.Graph) and cached; thread-safe.
  const std::vector<double>& distances_from(std::size_t source) const;
  /// Shortest path from -> to inclusive of both ends; empty if unreachable.
  std::vector<std::uint32_t> shortest_path(std::size_t from, std::size_t to) const;
  /// Next viewpoint on the shortest path from -> to (== to when adjacent, == from when equal).
  std::optional<std::uint32_t> next_hop(std::size_t from, std::size_t to) const;
  /// Compute every row now (all pairs; thread-safe, idempotent).
  void ensure_shortest_paths() const;
  /// Number of source rows computed so far (for tests and benchmarks).
  std::size_t rows_computed() const;

  /// Path of the file the graph was read from ("" if built in memory); used in error messages.
  const std::string& source() const { return source_; }
  /// Number of included panoramas.
  std::size_t included_count() const;

 private:
  struct Rows;
  struct Row;
  const Row& row(std::size_t source) const;
  std::string scan_id_;
  std::string source_;
  std::vector<Panorama> panoramas_;
  std::vector<Position> positions_;
  std::vector<PositionF> positions_f_;
  std::vector<std::vector<std::uint32_t>> adjacency_;
  std::unordered_map<std::string, std::uint32_t> index_;
  mutable std::unique_ptr<Rows> rows_;
};

/// A connectivity directory: scans.txt + <scan>_connectivity.json, loaded lazily per scan.
class NavGraphSet {
 public:
  /// dir must contain scans.txt (else DataError naming it). Nothing else is read yet.
  explicit NavGraphSet(std::string dir);
  ~NavGraphSet();

  const std::string& dir() const { return dir_; }
  const std::vector<std::string>& scans() const { return scans_; }
  bool has_scan(const std::string& scan) const;
  /// Loads on first use (thread-safe); unknown scan -> DataError naming dir and scan.
  const ScanGraph& scan(const std::string& scan) const;
  /// The same for a scan named by a record of another file (an R2R entry): unknown or without
  /// a connectivity file -> DataError naming that file, record and field 'scan'.
  const ScanGraph& scan_for(const std::string& scan, const std::string& file,
                            const std::string& record) const;
  /// <dir>/<scan>_connectivity.json
  std::string connectivity_file(const std::string& scan) const;

 private:
  struct Impl;
  std::string dir_;
  std::vector<std::string> scans_;
  std::unique_ptr<Impl> impl_;
};

/// Read one <scan>_connectivity.json; errors name the file, the record and the field.
ScanGraph read_connectivity(const std::string& path, const std::string& scan_id);
/// Serialise records exactly as the MatterSim distribution does (compact JSON, keys in the order
/// image_id, pose, included, visible, unobstructed, height; numbers in shortest round-trip form
/// written as JavaScript does, e.g. 0.0000403454 not 4.03454e-05). Reading a distributed file and
/// writing it back gives identical bytes.
std::string write_connectivity(const std::vector<Panorama>& panoramas);
/// Read scans.txt (one id per line).
std::vector<std::string> read_scans_txt(const std::string& path);
/// A double written as JavaScript's Number.prototype.toString does: shortest round-trip digits,
/// plain notation for decimal exponents -7 < e < 21 (0.0000403454, 123, 1.5), otherwise
/// exponential (1.2602e-7, 1e+21); -0 -> "0". Non-finite values -> vln::InternalError.
std::string format_js_number(double value);

}  // namespace vln::graph
