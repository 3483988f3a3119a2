// ScanGraph: flat arrays, O(1) id look-up, adjacency as the R2R tasks build it, lazy APSP.
#include "vln/graph/nav_graph.hpp"

#include <atomic>
#include <boost/graph/adjacency_list.hpp>
#include <boost/graph/dijkstra_shortest_paths_no_color_map.hpp>
#include <cmath>
#include <limits>
#include <mutex>
#include <sstream>
#include <utility>

#include "vln/core/error.hpp"
#include "vln/core/log.hpp"

namespace vln::graph {

// All-pairs results. dist is row-major by source (dist[from * n + to]), so a distance is the one
// a single-source Dijkstra from `from` computes, like networkx's all_pairs_dijkstra_path_length.
// toward[to * n + v] is v's predecessor in the shortest-path tree rooted at `to`; on an
// undirected graph that is v's next hop toward `to`, so paths come out in walking order.
// One Dijkstra source: distances from it and the predecessor of every vertex in its tree.
// Because the graph is undirected, the predecessor of v in the tree of `to` is the next hop
// from v toward `to`.
struct ScanGraph::Row {
  std::once_flag once;
  std::vector<double> dist;
  std::vector<std::uint32_t> pred;
};
struct ScanGraph::Rows {
  using BoostGraph =
      boost::adjacency_list<boost::vecS, boost::vecS, boost::undirectedS, boost::no_property,
                            boost::property<boost::edge_weight_t, double>>;
  std::once_flag graph_once;
  BoostGraph graph;
  std::unique_ptr<Row[]> rows;
  std::atomic<std::size_t> computed{0};
};

namespace {

std::string record_name(std::size_t i, const std::string& image_id) {
  std::string name = "record " + std::to_string(i);
  if (!image_id.empty()) name += " (image_id " + image_id + ")";
  return name;
}

constexpr std::uint32_t kNoVertex = std::numeric_limits<std::uint32_t>::max();

// MatterSim reads poses as float32: a finite double beyond float range (1e308) would become inf
// there and in our float32 positions, and be written out as null.
void check_pose(const std::string& file, std::size_t i, const Panorama& p) {
  constexpr double kFloatMax = std::numeric_limits<float>::max();
  for (std::size_t k = 0; k < p.pose.size(); ++k) {
    if (std::isfinite(p.pose[k]) && std::fabs(p.pose[k]) <= kFloatMax) continue;
    std::ostringstream problem;
    problem << "element " << k
            << ": expected a finite number within float32 range (|x| <= " << kFloatMax << "), got "
            << p.pose[k];
    throw DataError(file, record_name(i, p.image_id), "pose", problem.str());
  }
}

// Asymmetric unobstructed pairs and self-loops are absent from the distributed files but accepted
// by both references: MatterSim follows each record's own list (directed, never i -> i), R2R's
// eval.py adds an undirected networkx edge for either direction (its symmetry assert aside) and
// a zero-length self-loop changes no distance. Keep both semantics and say so, once per file.
void warn_irregular_edges(const std::string& file, const std::vector<Panorama>& panoramas) {
  const std::size_t n = panoramas.size();
  std::size_t asymmetric = 0, loops = 0;
  std::string first_pair, first_loop;
  for (std::size_t i = 0; i < n; ++i) {
    const auto& row = panoramas[i].unobstructed;
    if (row[i] && loops++ == 0) first_loop = panoramas[i].image_id;
    for (std::size_t j = i + 1; j < n; ++j) {
      if (row[j] == panoramas[j].unobstructed[i]) continue;
      if (asymmetric++ == 0) {
        const std::size_t from = row[j] ? i : j, to = row[j] ? j : i;
        first_pair = panoramas[from].image_id + " -> " + panoramas[to].image_id +
                     " is unobstructed, " + panoramas[to].image_id + " -> " +
                     panoramas[from].image_id + " is not";
      }
    }
  }
  if (asymmetric == 0 && loops == 0) return;
  std::ostringstream msg;
  msg << file << ":";
  if (asymmetric > 0)
    msg << " " << asymmetric << " asymmetric unobstructed pair(s), first: " << first_pair
        << " (the simulator moves only where a record's own list allows, as MatterSim; distances "
           "and shortest paths use the edge both ways, as eval.py's undirected graph)"
        << (loops > 0 ? ";" : "");
  if (loops > 0)
    msg << " " << loops << " self-loop(s), first: " << first_loop
        << " (ignored: never a navigable location, as MatterSim; no distance changes, as eval.py)";
  VLN_WARN(msg.str());
}

}  // namespace

ScanGraph::ScanGraph(std::string scan_id, std::vector<Panorama> panoramas, std::string source)
    : scan_id_(std::move(scan_id)),
      source_(std::move(source)),
      panoramas_(std::move(panoramas)),
      rows_(std::make_unique<Rows>()) {
  const std::string& file = source_.empty() ? scan_id_ : source_;
  const std::size_t n = panoramas_.size();
  VLN_CHECK(n < kNoVertex, "too many panoramas: " << n);
  positions_.resize(n);
  positions_f_.resize(n);
  adjacency_.resize(n);
  index_.reserve(n * 2);
  for (std::size_t i = 0; i < n; ++i) {
    const Panorama& p = panoramas_[i];
    if (p.visible.size() != n)
      throw DataError(file, record_name(i, p.image_id), "visible",
                      "expected " + std::to_string(n) + " entries (one per record), got " +
                          std::to_string(p.visible.size()));
    if (p.unobstructed.size() != n)
      throw DataError(file, record_name(i, p.image_id), "unobstructed",
                      "expected " + std::to_string(n) + " entries (one per record), got " +
                          std::to_string(p.unobstructed.size()));
    if (!index_.emplace(p.image_id, static_cast<std::uint32_t>(i)).second)
      throw DataError(
          file, record_name(i, p.image_id), "image_id",
          "duplicate viewpoint id (also record " + std::to_string(index_.at(p.image_id)) + ")");
    check_pose(file, i, p);
    positions_[i] = Position{p.pose[3], p.pose[7], p.pose[11]};
    // MatterSim reads the pose as float (jsoncpp asFloat) and computes with glm::vec3.
    positions_f_[i] = PositionF{static_cast<float>(p.pose[3]), static_cast<float>(p.pose[7]),
                                static_cast<float>(p.pose[11])};
  }
  warn_irregular_edges(file, panoramas_);
  // Undirected edge when both ends are included and either record marks it unobstructed, as
  // networkx's add_edge in R2R's load_nav_graphs builds it (the distributed files are symmetric,
  // so "either" and "both" agree there). The simulator reads each record's own list (directed).
  std::vector<std::vector<bool>> edge(n, std::vector<bool>(n, false));
  for (std::size_t i = 0; i < n; ++i) {
    if (!panoramas_[i].included) continue;
    for (std::size_t j = 0; j < n; ++j) {
      if (j == i || !panoramas_[j].included || !panoramas_[i].unobstructed[j]) continue;
      edge[i][j] = edge[j][i] = true;
    }
  }
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t j = 0; j < n; ++j)
      if (edge[i][j]) adjacency_[i].push_back(static_cast<std::uint32_t>(j));
}

ScanGraph::~ScanGraph() = default;
ScanGraph::ScanGraph(ScanGraph&&) noexcept = default;
ScanGraph& ScanGraph::operator=(ScanGraph&&) noexcept = default;

std::optional<std::size_t> ScanGraph::index(const std::string& viewpoint_id) const {
  auto it = index_.find(viewpoint_id);
  if (it == index_.end()) return std::nullopt;
  return it->second;
}

std::size_t ScanGraph::index_or_throw(const std::string& viewpoint_id) const {
  auto ix = index(viewpoint_id);
  if (!ix)
    throw DataError(source_.empty() ? scan_id_ : source_, "scan " + scan_id_, "viewpointId",
                    "unknown viewpoint id '" + viewpoint_id + "'");
  return *ix;
}

std::size_t ScanGraph::included_count() const {
  std::size_t count = 0;
  for (const auto& p : panoramas_) count += p.included ? 1 : 0;
  return count;
}

bool ScanGraph::adjacent(std::size_t a, std::size_t b) const {
  const auto& nb = adjacency_.at(a);
  for (auto j : nb)
    if (j == b) return true;
  return false;
}

namespace {
// volatile so the compiler cannot rewrite pow(x, 2) as x * x or pow(x, 0.5) as sqrt: CPython
// calls C pow for float **, and on the real graphs x * x differs from it in the last bit on 26
// of 42,936 edges.
volatile double g_two = 2.0;
volatile double g_half = 0.5;
}  // namespace

double r2r_distance(const Position& a, const Position& b) {
  const double two = g_two, half = g_half;
  return std::pow(std::pow(a.x - b.x, two) + std::pow(a.y - b.y, two) + std::pow(a.z - b.z, two),
                  half);
}

double ScanGraph::edge_length(std::size_t a, std::size_t b) const {
  return r2r_distance(positions_.at(a), positions_.at(b));
}

std::size_t ScanGraph::edge_count() const {
  std::size_t twice = 0;
  for (const auto& nb : adjacency_) twice += nb.size();
  return twice / 2;
}

const ScanGraph::Row& ScanGraph::row(std::size_t source) const {
  VLN_CHECK(source < size(), "panorama index " << source << " out of range (" << size() << ")");
  const std::size_t n = size();
  std::call_once(rows_->graph_once, [&] {
    rows_->graph = Rows::BoostGraph(n);
    for (std::size_t i = 0; i < n; ++i)
      for (auto j : adjacency_[i])
        if (j > i) boost::add_edge(i, j, edge_length(i, j), rows_->graph);
    rows_->rows = std::make_unique<Row[]>(n);
  });
  Row& r = rows_->rows[source];
  std::call_once(r.once, [&] {
    const auto& g = rows_->graph;
    std::vector<double> dist(n, std::numeric_limits<double>::infinity());
    std::vector<Rows::BoostGraph::vertex_descriptor> pred(n);
    auto index = boost::get(boost::vertex_index, g);
    boost::dijkstra_shortest_paths_no_color_map(
        g, source,
        boost::predecessor_map(boost::make_iterator_property_map(pred.begin(), index))
            .distance_map(boost::make_iterator_property_map(dist.begin(), index))
            .distance_inf(std::numeric_limits<double>::infinity()));
    r.pred.assign(n, kNoVertex);
    for (std::size_t v = 0; v < n; ++v)
      if (std::isfinite(dist[v])) r.pred[v] = static_cast<std::uint32_t>(pred[v]);
    r.dist = std::move(dist);
    rows_->computed.fetch_add(1);
  });
  return r;
}

void ScanGraph::ensure_shortest_paths() const {
  for (std::size_t s = 0; s < size(); ++s) row(s);
}

std::size_t ScanGraph::rows_computed() const {
  return rows_->computed.load();
}

const std::vector<double>& ScanGraph::distances_from(std::size_t source) const {
  return row(source).dist;
}

double ScanGraph::distance(std::size_t from, std::size_t to) const {
  VLN_CHECK(to < size(), "index out of range: " << to);
  return row(from).dist[to];
}

std::optional<std::uint32_t> ScanGraph::next_hop(std::size_t from, std::size_t to) const {
  VLN_CHECK(from < size(), "index out of range: " << from);
  if (from == to) return static_cast<std::uint32_t>(from);
  std::uint32_t hop = row(to).pred[from];
  if (hop == kNoVertex) return std::nullopt;
  return hop;
}

std::vector<std::uint32_t> ScanGraph::shortest_path(std::size_t from, std::size_t to) const {
  VLN_CHECK(from < size() && to < size(), "index out of range: " << from << ", " << to);
  const Row& toward = row(to);
  std::vector<std::uint32_t> path;
  if (from != to && toward.pred[from] == kNoVertex) return path;
  std::uint32_t v = static_cast<std::uint32_t>(from);
  path.push_back(v);
  while (v != to) {
    v = toward.pred[v];
    path.push_back(v);
  }
  return path;
}

}  // namespace vln::graph
