// ScanGraph: flat arrays, O(1) id look-up, adjacency as the R2R tasks build it, lazy APSP.
#include "vln/graph/nav_graph.hpp"

#include <boost/graph/adjacency_list.hpp>
#include <boost/graph/dijkstra_shortest_paths.hpp>
#include <cmath>
#include <limits>
#include <mutex>
#include <utility>

#include "vln/core/error.hpp"

namespace vln::graph {

// All-pairs results. dist is row-major by source (dist[from * n + to]), so a distance is the one
// a single-source Dijkstra from `from` computes, like networkx's all_pairs_dijkstra_path_length.
// toward[to * n + v] is v's predecessor in the shortest-path tree rooted at `to`; on an
// undirected graph that is v's next hop toward `to`, so paths come out in walking order.
struct ScanGraph::Apsp {
  std::once_flag once;
  std::vector<double> dist;
  std::vector<std::uint32_t> toward;
};

namespace {

std::string record_name(std::size_t i, const std::string& image_id) {
  std::string name = "record " + std::to_string(i);
  if (!image_id.empty()) name += " (image_id " + image_id + ")";
  return name;
}

constexpr std::uint32_t kNoVertex = std::numeric_limits<std::uint32_t>::max();

}  // namespace

ScanGraph::ScanGraph(std::string scan_id, std::vector<Panorama> panoramas, std::string source)
    : scan_id_(std::move(scan_id)),
      source_(std::move(source)),
      panoramas_(std::move(panoramas)),
      apsp_(std::make_unique<Apsp>()) {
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
      throw DataError(file, record_name(i, p.image_id), "image_id",
                      "duplicate viewpoint id (also record " +
                          std::to_string(index_.at(p.image_id)) + ")");
    positions_[i] = Position{p.pose[3], p.pose[7], p.pose[11]};
    // MatterSim reads the pose as float (jsoncpp asFloat) and computes with glm::vec3.
    positions_f_[i] = PositionF{static_cast<float>(p.pose[3]), static_cast<float>(p.pose[7]),
                                static_cast<float>(p.pose[11])};
  }
  // Undirected edge when both ends are included and either record marks it unobstructed (the
  // distributed files are symmetric, so "either" and "both" agree there).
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

double ScanGraph::edge_length(std::size_t a, std::size_t b) const {
  // Same arithmetic as R2R's utils.distance: squared differences summed in x, y, z order,
  // then ** 0.5 (Python's float pow == C pow).
  const Position& p = positions_.at(a);
  const Position& q = positions_.at(b);
  const double dx = p.x - q.x, dy = p.y - q.y, dz = p.z - q.z;
  return std::pow(dx * dx + dy * dy + dz * dz, 0.5);
}

std::size_t ScanGraph::edge_count() const {
  std::size_t twice = 0;
  for (const auto& nb : adjacency_) twice += nb.size();
  return twice / 2;
}

void ScanGraph::ensure_shortest_paths() const {
  std::call_once(apsp_->once, [this] {
    using BoostGraph =
        boost::adjacency_list<boost::vecS, boost::vecS, boost::undirectedS, boost::no_property,
                              boost::property<boost::edge_weight_t, double>>;
    const std::size_t n = size();
    BoostGraph g(n);
    for (std::size_t i = 0; i < n; ++i)
      for (auto j : adjacency_[i])
        if (j > i) boost::add_edge(i, j, edge_length(i, j), g);
    std::vector<double> dist(n * n, std::numeric_limits<double>::infinity());
    std::vector<std::uint32_t> toward(n * n, kNoVertex);
    std::vector<double> d(n);
    std::vector<BoostGraph::vertex_descriptor> pred(n);
    for (std::size_t s = 0; s < n; ++s) {
      boost::dijkstra_shortest_paths(
          g, s,
          boost::predecessor_map(boost::make_iterator_property_map(
                                     pred.begin(), boost::get(boost::vertex_index, g)))
              .distance_map(
                  boost::make_iterator_property_map(d.begin(), boost::get(boost::vertex_index, g)))
              .distance_inf(std::numeric_limits<double>::infinity()));
      for (std::size_t v = 0; v < n; ++v) {
        if (!std::isfinite(d[v])) continue;
        dist[s * n + v] = d[v];
        toward[s * n + v] = static_cast<std::uint32_t>(pred[v]);
      }
    }
    apsp_->dist = std::move(dist);
    apsp_->toward = std::move(toward);
  });
}

double ScanGraph::distance(std::size_t from, std::size_t to) const {
  VLN_CHECK(from < size() && to < size(), "index out of range: " << from << ", " << to);
  ensure_shortest_paths();
  return apsp_->dist[from * size() + to];
}

std::optional<std::uint32_t> ScanGraph::next_hop(std::size_t from, std::size_t to) const {
  VLN_CHECK(from < size() && to < size(), "index out of range: " << from << ", " << to);
  ensure_shortest_paths();
  if (from == to) return static_cast<std::uint32_t>(from);
  std::uint32_t hop = apsp_->toward[to * size() + from];
  if (hop == kNoVertex) return std::nullopt;
  return hop;
}

std::vector<std::uint32_t> ScanGraph::shortest_path(std::size_t from, std::size_t to) const {
  VLN_CHECK(from < size() && to < size(), "index out of range: " << from << ", " << to);
  ensure_shortest_paths();
  std::vector<std::uint32_t> path;
  if (from != to && apsp_->toward[to * size() + from] == kNoVertex) return path;
  std::uint32_t v = static_cast<std::uint32_t>(from);
  path.push_back(v);
  while (v != to) {
    v = apsp_->toward[to * size() + v];
    path.push_back(v);
  }
  return path;
}

}  // namespace vln::graph
