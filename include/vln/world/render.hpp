// Panorama renderer: the 36 discretized views of MatterSim (12 headings x elevations -30, 0,
// +30 degrees; view index = heading_step + 12 * row, see geom/angles.hpp) by ray casting a
// House, with RGB (simple Lambert shading), depth and semantic labels per pixel.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "vln/world/house.hpp"
#include "vln/world/ray_caster.hpp"

namespace vln::world {

/// What a triangle belongs to.
struct Surface {
  int category = 0;  ///< object category, or category_wall/floor/ceiling()
  int object = -1;   ///< object id, -1 for structure
  int room = -1;     ///< room id; walls: the room the face looks into (-1 outside the house)
  std::array<float, 3> albedo{};  ///< linear RGB in [0, 1]; walls: that room's wall colour
};

/// One rendered view. Pixels are row-major, row 0 at the top.
struct ViewImage {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;   ///< 3 per pixel, RGB order
  std::vector<float> depth;        ///< metres along the ray; 0 where nothing was hit
  std::vector<std::int32_t> object;    ///< object id or -1
  std::vector<std::int32_t> category;  ///< category index or -1
  std::vector<std::int32_t> room;      ///< room id of the surface seen, or -1
};

/// Camera intrinsics for the views. MatterSim's R2R setting is 640x480, vfov 60 degrees; we
/// render far smaller for features (same field of view, same 4:3 aspect).
struct CameraConfig {
  int width = 32;       ///< pixels; height = width * 3 / 4 unless set
  int height = 24;
  double vfov = 1.0471975511965976;  ///< vertical field of view (radians), 60 degrees
};

/// A house turned into a triangle mesh with per-triangle surfaces, and its ray caster.
class HouseScene {
 public:
  explicit HouseScene(const House& house);
  const House& house() const { return house_; }
  const RayCaster& caster() const { return *caster_; }
  const TriangleMesh& mesh() const { return mesh_; }
  const Surface& surface(std::uint32_t triangle) const { return surfaces_[triangle]; }

  /// Camera rays of one view (heading, elevation in radians, MatterSim convention) from
  /// `eye` (metres): row-major pixels, unit directions. Renders use these rays.
  static PinholeRays pinhole(const std::array<double, 3>& eye, double heading, double elevation,
                             const CameraConfig& camera);
  /// The same rays as explicit arrays.
  static void view_rays(const std::array<double, 3>& eye, double heading, double elevation,
                        const CameraConfig& camera, RayBatch& rays);
  /// Renders one view.
  ViewImage render_view(const std::array<double, 3>& eye, double heading, double elevation,
                        const CameraConfig& camera) const;
  /// Renders the 36 discretized views (index = heading_step + 12 * row).
  std::vector<ViewImage> render_panorama(const std::array<double, 3>& eye,
                                         const CameraConfig& camera) const;
  /// Equirectangular preview: heading 0..2pi left to right (0 = +y at the left edge),
  /// elevation +90..-90 degrees top to bottom. RGB only.
  ViewImage render_equirect(const std::array<double, 3>& eye, int width, int height) const;

  /// Shades and labels `hits` into `image` (pixel k = hit k; width/height are left as they are).
  /// Misses get black, depth 0 and labels -1.
  void shade(const std::vector<RayHit>& hits, ViewImage& image) const;

 private:
  /// What shading needs of a triangle, packed for the per-pixel loop.
  struct TriangleShading {
    float rgb[3];  ///< albedo x Lambert term x 255 (before the distance falloff)
    std::int32_t object, category, room;
  };
  void render_view_into(const std::array<double, 3>& eye, double heading, double elevation,
                        const CameraConfig& camera, std::vector<RayHit>& hits,
                        ViewImage& image) const;
  void add_box(double x0, double y0, double z0, double x1, double y1, double z1,
               const Surface& surface);
  void add_quad_z(double x0, double y0, double x1, double y1, double z, const Surface& surface);
  void add_quad(const std::array<double, 3>& p0, const std::array<double, 3>& p1,
                const std::array<double, 3>& p2, const std::array<double, 3>& p3,
                const Surface& surface);
  void add_wall(const Wall& wall);

  House house_;
  TriangleMesh mesh_;
  std::vector<Surface> surfaces_;
  std::vector<TriangleShading> shading_;
  std::unique_ptr<RayCaster> caster_;
};

}  // namespace vln::world
