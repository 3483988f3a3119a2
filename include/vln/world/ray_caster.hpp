// Ray casting over a static triangle mesh. Embree 3 is an implementation detail (pimpl): no
// Embree type appears here. Rays are cast in batches (streams of coherent rays), which is how
// the panorama renderer reaches close to bare-Embree throughput (see bench/bench_world.cpp).
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <vector>

namespace vln::world {

/// Triangle soup in world coordinates (metres).
struct TriangleMesh {
  std::vector<float> vertices;         ///< x, y, z per vertex
  std::vector<std::uint32_t> indices;  ///< 3 vertex indices per triangle
  std::size_t triangle_count() const { return indices.size() / 3; }
};

constexpr std::uint32_t kNoHit = std::numeric_limits<std::uint32_t>::max();

/// Closest hit of one ray. `triangle` == kNoHit on a miss (then t is +inf).
struct RayHit {
  float t = std::numeric_limits<float>::infinity();  ///< distance along the unit direction (m)
  std::uint32_t triangle = kNoHit;                    ///< index into the mesh's triangles
  float nx = 0, ny = 0, nz = 0;                       ///< unnormalised geometric normal
};

/// A batch of rays as structure-of-arrays-free plain arrays (xyz interleaved per ray).
struct RayBatch {
  std::vector<float> origins;     ///< 3 per ray
  std::vector<float> directions;  ///< 3 per ray, unit length
  std::size_t size() const { return origins.size() / 3; }
  void clear() {
    origins.clear();
    directions.clear();
  }
  void add(float ox, float oy, float oz, float dx, float dy, float dz) {
    origins.insert(origins.end(), {ox, oy, oz});
    directions.insert(directions.end(), {dx, dy, dz});
  }
};

class RayCaster {
 public:
  /// Builds the acceleration structure (single-threaded so results and timing are
  /// reproducible; parallelism happens over scans). The mesh is copied.
  explicit RayCaster(const TriangleMesh& mesh);
  ~RayCaster();
  RayCaster(const RayCaster&) = delete;
  RayCaster& operator=(const RayCaster&) = delete;

  /// Closest hits of `rays` within (0, t_far]; hits is resized to rays.size(). Rays of one
  /// batch should be coherent (e.g. one camera view) for speed.
  void intersect(const RayBatch& rays, float t_far, std::vector<RayHit>& hits) const;
  /// For each ray: true if anything is hit within (0, t_far[i]].
  void occluded(const RayBatch& rays, const std::vector<float>& t_far,
                std::vector<bool>& blocked) const;
  /// Convenience: is the straight segment a -> b (metres) blocked?
  bool segment_blocked(const float a[3], const float b[3]) const;

  std::size_t triangle_count() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vln::world
