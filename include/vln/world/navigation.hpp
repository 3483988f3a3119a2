// Navigation graphs for synthetic houses: viewpoints in free space at camera height about
// 2 m apart (one in every doorway), edges where clearance rays along the straight segment hit
// nothing and the segment is short, pruned like Matterport3D's graphs (Gabriel rule), made
// connected; plus R2R-like episode paths sampled as shortest paths. The graph itself (records,
// adjacency, edge lengths, shortest paths) is a vln::graph::ScanGraph, the one the simulator and
// evaluator read back from <scan>_connectivity.json; this module adds only what it knows of
// each viewpoint (room, doorway).
#pragma once

#include <array>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "vln/core/rng.hpp"
#include "vln/graph/nav_graph.hpp"
#include "vln/world/render.hpp"

namespace vln::world {

struct NavConfig {
  double spacing = 2.0;                ///< nominal viewpoint spacing inside rooms (m)
  double min_separation_factor = 0.8;  ///< viewpoints at least factor * spacing apart
  double density = 2.5;     ///< target viewpoints per (spacing^2) of free floor, before separation
  double clearance = 0.35;  ///< free radius around a viewpoint (m), checked by rays
  double max_edge = 4.5;    ///< longest edge (m); Matterport3D has 7 % of its edges over 4 m
  /// Drop (i,j) if some k has d_ik^2 + d_kj^2 < beta * d_ij^2 (0.5 keeps everything; 1 is the
  /// Gabriel graph). 0.525 only removes edges that pass right by another viewpoint.
  double gabriel_beta = 0.525;
  /// Drop (i,j) if i has a nearer neighbour k within this many degrees of the direction of j and
  /// (k,j) is an edge: j lies behind k, one hop further. With both linked the low-level
  /// teacher's `forward` (navigable index 1) takes the nearer one and replans, sometimes into a
  /// loop. 6 brings such pairs (within 10 degrees, per viewpoint) from 0.30 to 0.09 (Matterport3D:
  /// 0.14) and the teacher's val_unseen SR within 20 actions from 0.886 to 0.940 (0.959); the
  /// mean degree goes from 4.00 to 3.78 (4.06). 0 = off.
  double behind_neighbor_deg = 6;
  double camera_height_min = 1.45, camera_height_max = 1.6;  ///< camera above floor (m)
  double door_separation = 1.2;  ///< min distance (m) of room viewpoints from doorway ones
  double lateral_offset = 0.15;  ///< clearance rays run this far left/right of the segment (m)
  std::array<double, 3> clearance_heights{0.3, 0.7, 1.2};  ///< heights (m) of the clearance rays
};

struct Viewpoint {
  std::string id;                  ///< 32 hex chars
  std::array<double, 3> position;  ///< camera position (m), z = camera height (floor at 0)
  int room = -1;                   ///< room containing it
  int door = -1;                   ///< door id if it stands in a doorway
};

/// One scan's navigation graph. `connectivity` holds MatterSim connectivity records (pose:
/// identity rotation = camera at heading 0 faces +y, z up; translation = position; height =
/// camera height above the floor; every record included; unobstructed = edges, visible = line of
/// sight at camera height, both symmetric), exactly what is written to the dataset.
struct NavGraph {
  std::vector<Viewpoint> viewpoints;  ///< index = panorama index in `connectivity`
  graph::ScanGraph connectivity;
};

/// Places viewpoints and builds edges; `rng` supplies jitter.
NavGraph build_nav_graph(const HouseScene& scene, const NavConfig& config, Rng& rng);

struct PathConstraints {
  int min_edges = 3, max_edges = 6;                ///< as R2R: paths of 4-7 viewpoints
  double min_distance = 5.0, max_distance = 20.0;  ///< metres along the path
  /// Within a hop count, a path of d metres is drawn with relative weight exp(-decay * d)
  /// (1/m; 0 = uniform).
  double distance_decay = 0.5;
};

struct SampledPath {
  std::vector<int> nodes;  ///< viewpoint indices, start first
  double distance = 0;     ///< metres
  double heading = 0;      ///< start heading (radians, [0, 2pi)), uniform random as in R2R
};

/// Up to `count` shortest paths (graph::ScanGraph: Dijkstra with the evaluator's edge lengths)
/// between distinct (start, goal) pairs satisfying `constraints`, in random order; a path is
/// the one the tree of shortest paths rooted at its start gives.
std::vector<SampledPath> sample_paths(const NavGraph& graph, std::size_t count,
                                      const PathConstraints& constraints, Rng& rng);
/// Same, never drawing a (start, goal) pair in `excluded` (viewpoint indices), e.g. the pairs the
/// dataset's splits already use. With `excluded` empty it draws exactly what the overload above
/// draws from the same rng.
std::vector<SampledPath> sample_paths(const NavGraph& graph, std::size_t count,
                                      const PathConstraints& constraints, Rng& rng,
                                      const std::set<std::pair<int, int>>& excluded);

}  // namespace vln::world
