// Ray casting over a static triangle mesh. Embree 3 is an implementation detail (pimpl): no
// Embree type appears here. Rays are cast in batches (streams of coherent rays), which is how
// the panorama renderer reaches close to the throughput of casting bare, pre-generated rays
// (see bench/bench_world.cpp).
#pragma once

#include <array>
#include <cmath>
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
  std::uint32_t triangle = kNoHit;                   ///< index into the mesh's triangles
  float nx = 0, ny = 0, nz = 0;                      ///< unnormalised geometric normal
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

/// The rays of one pinhole-camera view, generated on the fly rather than stored: ray k is pixel
/// (column k % width, row k / width), rows from the top, and looks along
/// normalize(row_base[row] + column_offset[column] * right) from `origin` (metres, world frame).
struct PinholeRays {
  std::array<float, 3> origin{};
  std::array<float, 3> right{};
  std::vector<float> column_offset;            ///< per column (tangent-plane units)
  std::vector<std::array<float, 3>> row_base;  ///< per row: forward + y_row * up
  std::size_t width() const { return column_offset.size(); }
  std::size_t height() const { return row_base.size(); }
  std::size_t size() const { return width() * height(); }
  /// Unit direction of pixel (column, row); the one formula every user of these rays shares.
  void direction(std::size_t column, std::size_t row, float out[3]) const {
    const std::array<float, 3>& b = row_base[row];
    const float x = column_offset[column];
    const float d0 = b[0] + x * right[0], d1 = b[1] + x * right[1], d2 = b[2] + x * right[2];
    const float inv = 1.0f / std::sqrt(d0 * d0 + d1 * d1 + d2 * d2);
    out[0] = d0 * inv;
    out[1] = d1 * inv;
    out[2] = d2 * inv;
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
  /// Same for the rays of a pinhole view (row-major pixels), written straight into Embree's
  /// ray buffers: no intermediate ray arrays.
  void intersect(const PinholeRays& rays, float t_far, std::vector<RayHit>& hits) const;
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
