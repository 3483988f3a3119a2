#include "vln/world/navigation.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <numeric>

#include "vln/core/error.hpp"
#include "vln/geom/angles.hpp"

namespace vln::world {
namespace {

double dist3(const std::array<double, 3>& a, const std::array<double, 3>& b) {
  return std::sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                   (a[2] - b[2]) * (a[2] - b[2]));
}

std::string viewpoint_id(const std::string& scan, std::size_t index) {
  std::uint64_t h1 = stable_hash(scan + ":" + std::to_string(index));
  std::uint64_t h2 = stable_hash(std::to_string(h1) + "/" + scan);
  char buf[33];
  std::snprintf(buf, sizeof(buf), "%016llx%016llx", static_cast<unsigned long long>(h1),
                static_cast<unsigned long long>(h2));
  return buf;
}

// Free space: the floor is directly below and nothing is within `clearance` around, at
// ankle, knee and chest height (8 directions).
bool is_free(const HouseScene& scene, double x, double y, double eye_z, double clearance) {
  RayBatch rays;
  std::vector<float> t_far;
  for (double z : {0.1, 0.5, 1.1}) {
    for (int k = 0; k < 8; ++k) {
      double a = k * geom::kPi / 4;
      rays.add(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z),
               static_cast<float>(std::cos(a)), static_cast<float>(std::sin(a)), 0.0f);
      t_far.push_back(static_cast<float>(clearance));
    }
  }
  std::vector<bool> blocked;
  scene.caster().occluded(rays, t_far, blocked);
  if (std::any_of(blocked.begin(), blocked.end(), [](bool b) { return b; })) return false;
  RayBatch down;
  down.add(static_cast<float>(x), static_cast<float>(y), static_cast<float>(eye_z), 0, 0, -1);
  std::vector<RayHit> hit;
  scene.caster().intersect(down, 10.0f, hit);
  if (hit[0].triangle == kNoHit) return false;
  int cat = scene.surface(hit[0].triangle).category;
  // Standing on a rug is fine; on anything else that is not floor is not.
  return cat == category_floor() || (cat < object_category_count() && !category(cat).obstacle &&
                                     category(cat).elevation == 0.0);
}

struct UnionFind {
  std::vector<std::size_t> parent;
  explicit UnionFind(std::size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  std::size_t find(std::size_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  bool unite(std::size_t a, std::size_t b) {
    a = find(a);
    b = find(b);
    if (a == b) return false;
    parent[std::max(a, b)] = std::min(a, b);
    return true;
  }
};

// Line of sight at camera height between every pair of viewpoints (symmetric; false on the
// diagonal).
std::vector<std::vector<bool>> line_of_sight(const HouseScene& scene,
                                             const std::vector<Viewpoint>& viewpoints) {
  const std::size_t m = viewpoints.size();
  RayBatch rays;
  std::vector<float> t_far;
  for (std::size_t a = 0; a < m; ++a)
    for (std::size_t b = a + 1; b < m; ++b) {
      const auto& p = viewpoints[a].position;
      const auto& q = viewpoints[b].position;
      double len = dist3(p, q);
      rays.add(static_cast<float>(p[0]), static_cast<float>(p[1]), static_cast<float>(p[2]),
               static_cast<float>((q[0] - p[0]) / len), static_cast<float>((q[1] - p[1]) / len),
               static_cast<float>((q[2] - p[2]) / len));
      t_far.push_back(static_cast<float>(len));
    }
  std::vector<bool> blocked;
  scene.caster().occluded(rays, t_far, blocked);
  std::vector<std::vector<bool>> visible(m, std::vector<bool>(m, false));
  std::size_t r = 0;
  for (std::size_t a = 0; a < m; ++a)
    for (std::size_t b = a + 1; b < m; ++b, ++r) visible[a][b] = visible[b][a] = !blocked[r];
  return visible;
}

// MatterSim connectivity records of the viewpoints (see NavGraph).
std::vector<graph::Panorama> connectivity_records(
    const std::vector<Viewpoint>& viewpoints, const std::vector<std::vector<bool>>& unobstructed,
    const std::vector<std::vector<bool>>& visible) {
  std::vector<graph::Panorama> out;
  for (std::size_t i = 0; i < viewpoints.size(); ++i) {
    const Viewpoint& v = viewpoints[i];
    graph::Panorama p;
    p.image_id = v.id;
    p.pose = {1, 0, 0, v.position[0], 0, 1, 0, v.position[1], 0, 0, 1, v.position[2], 0, 0, 0, 1};
    p.included = true;
    p.visible = visible[i];
    p.unobstructed = unobstructed[i];
    p.height = v.position[2];
    out.push_back(std::move(p));
  }
  return out;
}

using BoolMatrix = std::vector<std::vector<bool>>;

// Viewpoints: one in every doorway, then dart throwing inside each room (random candidates,
// greedy minimum separation) until its free floor area is covered at the nominal spacing;
// fills space around furniture better than a grid.
std::vector<Viewpoint> place_viewpoints(const HouseScene& scene, const NavConfig& config,
                                        Rng& rng) {
  const House& house = scene.house();
  std::vector<Viewpoint> points;
  auto eye_height = [&] { return rng.uniform(config.camera_height_min, config.camera_height_max); };
  for (const Door& d : house.doors) {
    Viewpoint v;
    v.position = {d.cx, d.cy, eye_height()};
    v.room = std::min(room_at(house, d.cx + (d.along_x ? 0 : 0.2), d.cy + (d.along_x ? 0.2 : 0)),
                      room_at(house, d.cx - (d.along_x ? 0 : 0.2), d.cy - (d.along_x ? 0.2 : 0)));
    v.door = d.id;
    points.push_back(v);
  }
  const double min_separation = config.min_separation_factor * config.spacing;
  for (const Room& room : house.rooms) {
    const Rect& r = room.bounds;
    double blocked_area = 0;
    for (const Object& o : house.objects)
      if (o.room == room.id && category(o.category).obstacle) blocked_area += o.sx * o.sy;
    double free_area = std::max(0.5, r.area() - blocked_area);
    int target = std::max(1, static_cast<int>(std::ceil(free_area * config.density /
                                                        (config.spacing * config.spacing))));
    int placed = 0;
    for (int attempt = 0; attempt < 400 && placed < target; ++attempt) {
      double inset = config.clearance;
      if (r.width() <= 2 * inset || r.height() <= 2 * inset) break;
      double x = rng.uniform(r.x0 + inset, r.x1 - inset);
      double y = rng.uniform(r.y0 + inset, r.y1 - inset);
      double z = eye_height();
      bool crowded = false;
      // Doorway viewpoints may have room viewpoints closer, so that edges through the door
      // can approach it steeply rather than along the wall.
      for (const Viewpoint& p : points)
        if (std::hypot(p.position[0] - x, p.position[1] - y) <
            (p.door >= 0 ? config.door_separation : min_separation))
          crowded = true;
      if (crowded || !is_free(scene, x, y, z, config.clearance)) continue;
      Viewpoint v;
      v.position = {x, y, z};
      v.room = room.id;
      points.push_back(v);
      ++placed;
    }
  }
  return points;
}

// Candidate edges: short, and every clearance ray along the segment is free.
BoolMatrix candidate_edges(const HouseScene& scene, const NavConfig& config,
                           const std::vector<Viewpoint>& points) {
  const std::size_t n = points.size();
  BoolMatrix candidate(n, std::vector<bool>(n, false));
  std::vector<std::pair<std::size_t, std::size_t>> pairs;
  RayBatch rays;
  std::vector<float> t_far;
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t j = i + 1; j < n; ++j) {
      const auto& a = points[i].position;
      const auto& b = points[j].position;
      double dx = b[0] - a[0], dy = b[1] - a[1], len = std::hypot(dx, dy);
      if (len > config.max_edge || len < 1e-6) continue;
      pairs.push_back({i, j});
      double ux = dx / len, uy = dy / len;
      for (double off : {-config.lateral_offset, 0.0, config.lateral_offset})
        for (double z : config.clearance_heights) {
          rays.add(static_cast<float>(a[0] - uy * off), static_cast<float>(a[1] + ux * off),
                   static_cast<float>(z), static_cast<float>(ux), static_cast<float>(uy), 0.0f);
          t_far.push_back(static_cast<float>(len));
        }
    }
  std::vector<bool> blocked;
  scene.caster().occluded(rays, t_far, blocked);
  const std::size_t kRaysPerPair = 3 * config.clearance_heights.size();
  for (std::size_t p = 0; p < pairs.size(); ++p) {
    bool any = false;
    for (std::size_t k = 0; k < kRaysPerPair; ++k) any = any || blocked[kRaysPerPair * p + k];
    if (!any)
      candidate[pairs[p].first][pairs[p].second] = candidate[pairs[p].second][pairs[p].first] =
          true;
  }
  return candidate;
}

double distance(const std::vector<Viewpoint>& points, std::size_t i, std::size_t j) {
  return dist3(points[i].position, points[j].position);
}

// A Gabriel-like graph of the candidates: an edge i-j stays unless a third viewpoint k, a
// candidate neighbour of both ends, has d_ik^2 + d_kj^2 < beta d_ij^2 (beta 1: k inside the
// circle on i-j as diameter).
BoolMatrix skeleton_edges(const std::vector<Viewpoint>& points, const BoolMatrix& candidate,
                          double beta) {
  const std::size_t n = points.size();
  const auto d = [&](std::size_t i, std::size_t j) { return distance(points, i, j); };
  BoolMatrix edge(n, std::vector<bool>(n, false));
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t j = i + 1; j < n; ++j) {
      if (!candidate[i][j]) continue;
      double dij2 = d(i, j) * d(i, j);
      bool witnessed = false;
      for (std::size_t k = 0; k < n && !witnessed; ++k)
        if (k != i && k != j && candidate[i][k] && candidate[k][j])
          witnessed = d(i, k) * d(i, k) + d(k, j) * d(k, j) < beta * dij2;
      if (!witnessed) edge[i][j] = edge[j][i] = true;
    }
  return edge;
}

// Drops i -> j where a shorter edge i -> k heads within `limit_deg` of it and k reaches j.
void drop_edges_behind_neighbours(const std::vector<Viewpoint>& points, double limit_deg,
                                  BoolMatrix& edge) {
  const std::size_t n = points.size();
  const auto d = [&](std::size_t i, std::size_t j) { return distance(points, i, j); };
  const double limit = geom::deg2rad(limit_deg);
  auto heading = [&](std::size_t from, std::size_t to) {
    return geom::heading_of_direction(points[to].position[0] - points[from].position[0],
                                      points[to].position[1] - points[from].position[1]);
  };
  std::vector<std::pair<std::size_t, std::size_t>> behind;
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t j = 0; j < n; ++j) {
      if (!edge[i][j]) continue;
      for (std::size_t k = 0; k < n; ++k)
        if (k != j && edge[i][k] && edge[k][j] && d(i, k) < d(i, j) &&
            std::abs(geom::wrap_to_pi(heading(i, j) - heading(i, k))) < limit) {
          behind.push_back({i, j});
          break;
        }
    }
  // All at once, so the result does not depend on the order; every dropped edge keeps a
  // path through strictly shorter edges (i -> k -> j), so no component splits.
  for (auto [i, j] : behind) edge[i][j] = edge[j][i] = false;
}

UnionFind components(const BoolMatrix& edge) {
  const std::size_t n = edge.size();
  UnionFind uf(n);
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t j = i + 1; j < n; ++j)
      if (edge[i][j]) uf.unite(i, j);
  return uf;
}

// Joins components with the shortest unobstructed candidate between them, one at a time.
void connect_components(const std::vector<Viewpoint>& points, const BoolMatrix& candidate,
                        BoolMatrix& edge) {
  const std::size_t n = points.size();
  for (;;) {
    UnionFind uf = components(edge);
    double best = 1e9;
    std::size_t bi = 0, bj = 0;
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t j = i + 1; j < n; ++j)
        if (candidate[i][j] && uf.find(i) != uf.find(j) && distance(points, i, j) < best) {
          best = distance(points, i, j);
          bi = i;
          bj = j;
        }
    if (best >= 1e9) return;
    edge[bi][bj] = edge[bj][bi] = true;
  }
}

// The viewpoints of the largest component, in index order.
std::vector<std::size_t> largest_component(const BoolMatrix& edge) {
  const std::size_t n = edge.size();
  UnionFind uf = components(edge);
  std::vector<std::size_t> component_size(n, 0);
  for (std::size_t i = 0; i < n; ++i) ++component_size[uf.find(i)];
  std::size_t keep_root = static_cast<std::size_t>(
      std::max_element(component_size.begin(), component_size.end()) - component_size.begin());
  std::vector<std::size_t> kept;
  for (std::size_t i = 0; i < n; ++i)
    if (uf.find(i) == keep_root) kept.push_back(i);
  return kept;
}

// The kept viewpoints, renumbered and named, with their edges and lines of sight.
NavGraph kept_graph(const HouseScene& scene, const std::vector<Viewpoint>& points,
                    const std::vector<std::size_t>& kept, const BoolMatrix& edge) {
  const std::string& scan = scene.house().scan_id;
  std::vector<Viewpoint> viewpoints;
  for (std::size_t a = 0; a < kept.size(); ++a) {
    viewpoints.push_back(points[kept[a]]);
    viewpoints.back().id = viewpoint_id(scan, a);
  }
  BoolMatrix unobstructed(kept.size(), std::vector<bool>(kept.size(), false));
  for (std::size_t a = 0; a < kept.size(); ++a)
    for (std::size_t b = 0; b < kept.size(); ++b) unobstructed[a][b] = edge[kept[a]][kept[b]];
  std::vector<graph::Panorama> records =
      connectivity_records(viewpoints, unobstructed, line_of_sight(scene, viewpoints));
  return NavGraph{std::move(viewpoints), graph::ScanGraph(scan, std::move(records))};
}

}  // namespace

NavGraph build_nav_graph(const HouseScene& scene, const NavConfig& config, Rng& rng) {
  const std::vector<Viewpoint> points = place_viewpoints(scene, config, rng);
  const std::size_t n = points.size();
  if (std::getenv("VLN_WORLD_DEBUG")) std::fprintf(stderr, "placed %zu viewpoints\n", n);
  VLN_CHECK(n >= 2, "house " << scene.house().scan_id << " has " << n << " viewpoints");
  const BoolMatrix candidate = candidate_edges(scene, config, points);
  BoolMatrix edge = skeleton_edges(points, candidate, config.gabriel_beta);
  if (config.behind_neighbor_deg > 0)
    drop_edges_behind_neighbours(points, config.behind_neighbor_deg, edge);
  connect_components(points, candidate, edge);
  return kept_graph(scene, points, largest_component(edge), edge);
}

std::vector<SampledPath> sample_paths(const NavGraph& graph, std::size_t count,
                                      const PathConstraints& constraints, Rng& rng) {
  return sample_paths(graph, count, constraints, rng, {});
}

std::vector<SampledPath> sample_paths(const NavGraph& graph, std::size_t count,
                                      const PathConstraints& constraints, Rng& rng,
                                      const std::set<std::pair<int, int>>& excluded) {
  const graph::ScanGraph& g = graph.connectivity;
  const std::size_t n = g.size();
  // Candidates grouped by hop count; each path first draws its hop count with R2R-like
  // weights (longer paths more common), so short paths do not dominate just by being numerous.
  struct Candidate {
    std::size_t start, goal;
    double order_key = 0;
  };
  const int groups = constraints.max_edges - constraints.min_edges + 1;
  std::vector<std::vector<Candidate>> by_hops(static_cast<std::size_t>(std::max(groups, 1)));
  for (std::size_t s = 0; s < n; ++s) {
    const std::vector<double>& distance = g.distances_from(s);
    for (std::size_t t = 0; t < n; ++t) {
      if (t == s || distance[t] < constraints.min_distance ||
          distance[t] > constraints.max_distance ||
          (!excluded.empty() && excluded.count({static_cast<int>(s), static_cast<int>(t)})))
        continue;
      // Hops back from t to s in the tree of shortest paths rooted at s.
      int hops = 0;
      for (std::size_t v = t; v != s && hops <= constraints.max_edges; v = *g.next_hop(v, s))
        ++hops;
      if (hops >= constraints.min_edges && hops <= constraints.max_edges)
        by_hops[static_cast<std::size_t>(hops - constraints.min_edges)].push_back({s, t});
    }
  }
  // Random order within a hop count, biased towards shorter paths: an exponential race with
  // rate exp(-distance_decay * metres) (a weighted shuffle). Shortest paths in our graphs run
  // along the longer edges; the bias brings metres per edge back to R2R's (about 2 m).
  for (auto& group : by_hops) {
    for (Candidate& c : group)
      c.order_key = -std::log(1.0 - rng.uniform()) *
                    std::exp(constraints.distance_decay * g.distance(c.start, c.goal));
    std::stable_sort(group.begin(), group.end(), [](const Candidate& a, const Candidate& b) {
      return a.order_key < b.order_key;
    });
  }
  std::vector<std::size_t> taken(by_hops.size(), 0);
  std::vector<SampledPath> out;
  while (out.size() < count) {
    std::vector<double> weights(by_hops.size(), 0.0);
    for (std::size_t h = 0; h < by_hops.size(); ++h)
      if (taken[h] < by_hops[h].size()) weights[h] = 1.0 + static_cast<double>(h);
    if (std::all_of(weights.begin(), weights.end(), [](double w) { return w == 0.0; })) break;
    std::size_t h = rng.categorical(weights);
    const Candidate& c = by_hops[h][taken[h]++];
    SampledPath p;
    // goal -> start walks the start's tree, the one the hops were counted in.
    for (std::uint32_t v : g.shortest_path(c.goal, c.start)) p.nodes.push_back(static_cast<int>(v));
    std::reverse(p.nodes.begin(), p.nodes.end());
    p.distance = g.distance(c.start, c.goal);
    p.heading = rng.uniform(0.0, geom::kTwoPi);
    out.push_back(std::move(p));
  }
  return out;
}

}  // namespace vln::world
