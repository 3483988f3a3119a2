#include "vln/world/render.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "vln/core/error.hpp"
#include "vln/geom/angles.hpp"

namespace vln::world {
namespace {

std::array<float, 3> albedo_of(int palette_index) {
  const auto& c = colour(palette_index).rgb;
  return {c[0] / 255.0f, c[1] / 255.0f, c[2] / 255.0f};
}

bool has_legs(const std::string& name) {
  return name == "dining table" || name == "coffee table" || name == "desk";
}

}  // namespace

HouseScene::HouseScene(const House& house) : house_(house) {
  for (const Room& room : house_.rooms) {
    Surface floor{category_floor(), -1, room.id, albedo_of(room.floor_colour)};
    add_quad_z(room.bounds.x0, room.bounds.y0, room.bounds.x1, room.bounds.y1, 0.0, floor);
    Surface ceiling{category_ceiling(), -1, room.id, {0.93f, 0.93f, 0.9f}};
    add_quad_z(room.bounds.x0, room.bounds.y0, room.bounds.x1, room.bounds.y1,
               house_.ceiling_height, ceiling);
  }
  const double half = kWallThickness / 2;
  for (const Wall& w : house_.walls) {
    Surface wall{category_wall(), -1, -1, {0.8f, 0.8f, 0.8f}};
    // Extend along the wall by half a thickness so corners close.
    add_box(std::min(w.x0, w.x1) - half, std::min(w.y0, w.y1) - half, w.z0,
            std::max(w.x0, w.x1) + half, std::max(w.y0, w.y1) + half, w.z1, wall);
  }
  for (const Object& o : house_.objects) {
    Surface s{o.category, o.id, o.room, albedo_of(o.colour)};
    double x0 = o.cx - o.sx / 2, x1 = o.cx + o.sx / 2, y0 = o.cy - o.sy / 2, y1 = o.cy + o.sy / 2;
    if (has_legs(category(o.category).name)) {
      double top = 0.05, leg = 0.06;
      add_box(x0, y0, o.z1 - top, x1, y1, o.z1, s);
      for (int corner = 0; corner < 4; ++corner) {
        double lx = corner % 2 ? x1 - leg : x0, ly = corner / 2 ? y1 - leg : y0;
        add_box(lx, ly, o.z0, lx + leg, ly + leg, o.z1 - top, s);
      }
    } else {
      add_box(x0, y0, o.z0, x1, y1, o.z1, s);
    }
  }
  caster_ = std::make_unique<RayCaster>(mesh_);
}

void HouseScene::add_quad_z(double x0, double y0, double x1, double y1, double z,
                            const Surface& surface) {
  auto base = static_cast<std::uint32_t>(mesh_.vertices.size() / 3);
  for (auto [x, y] : {std::pair{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}})
    mesh_.vertices.insert(mesh_.vertices.end(),
                          {static_cast<float>(x), static_cast<float>(y), static_cast<float>(z)});
  mesh_.indices.insert(mesh_.indices.end(), {base, base + 1, base + 2, base, base + 2, base + 3});
  surfaces_.push_back(surface);
  surfaces_.push_back(surface);
}

void HouseScene::add_box(double x0, double y0, double z0, double x1, double y1, double z1,
                         const Surface& surface) {
  auto base = static_cast<std::uint32_t>(mesh_.vertices.size() / 3);
  for (int k = 0; k < 8; ++k) {
    double x = k & 1 ? x1 : x0, y = k & 2 ? y1 : y0, z = k & 4 ? z1 : z0;
    mesh_.vertices.insert(mesh_.vertices.end(),
                          {static_cast<float>(x), static_cast<float>(y), static_cast<float>(z)});
  }
  // 6 faces as corner indices (bit 0 = x, bit 1 = y, bit 2 = z).
  const std::uint32_t faces[6][4] = {{0, 2, 6, 4}, {1, 5, 7, 3}, {0, 4, 5, 1},
                                     {2, 3, 7, 6}, {0, 1, 3, 2}, {4, 6, 7, 5}};
  for (const auto& f : faces) {
    mesh_.indices.insert(mesh_.indices.end(), {base + f[0], base + f[1], base + f[2], base + f[0],
                                               base + f[2], base + f[3]});
    surfaces_.push_back(surface);
    surfaces_.push_back(surface);
  }
}

void HouseScene::view_rays(const std::array<double, 3>& eye, double heading, double elevation,
                           const CameraConfig& camera, RayBatch& rays) {
  rays.clear();
  const double ch = std::cos(heading), sh = std::sin(heading);
  const double ce = std::cos(elevation), se = std::sin(elevation);
  // Forward (sin h cos e, cos h cos e, sin e); right (cos h, -sin h, 0); up = right x forward.
  const double f[3] = {sh * ce, ch * ce, se};
  const double r[3] = {ch, -sh, 0.0};
  const double u[3] = {r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2],
                       r[0] * f[1] - r[1] * f[0]};
  const double tan_v = std::tan(camera.vfov / 2);
  const double tan_h = tan_v * camera.width / camera.height;
  const std::size_t n = static_cast<std::size_t>(camera.width) * static_cast<std::size_t>(camera.height);
  rays.origins.resize(3 * n);
  rays.directions.resize(3 * n);
  // Per-column and per-row offsets once; then one normalisation per pixel (float math).
  std::vector<float> col(static_cast<std::size_t>(camera.width));
  for (int i = 0; i < camera.width; ++i)
    col[static_cast<std::size_t>(i)] = static_cast<float>((2.0 * (i + 0.5) / camera.width - 1.0) * tan_h);
  const float ox = static_cast<float>(eye[0]), oy = static_cast<float>(eye[1]),
              oz = static_cast<float>(eye[2]);
  const float rf[3] = {static_cast<float>(r[0]), static_cast<float>(r[1]), static_cast<float>(r[2])};
  float* o = rays.origins.data();
  float* dir = rays.directions.data();
  for (int j = 0; j < camera.height; ++j) {
    float y = static_cast<float>((1.0 - 2.0 * (j + 0.5) / camera.height) * tan_v);
    float base[3] = {static_cast<float>(f[0] + y * u[0]), static_cast<float>(f[1] + y * u[1]),
                     static_cast<float>(f[2] + y * u[2])};
    for (int i = 0; i < camera.width; ++i) {
      float x = col[static_cast<std::size_t>(i)];
      float d0 = base[0] + x * rf[0], d1 = base[1] + x * rf[1], d2 = base[2] + x * rf[2];
      float inv = 1.0f / std::sqrt(d0 * d0 + d1 * d1 + d2 * d2);
      o[0] = ox;
      o[1] = oy;
      o[2] = oz;
      dir[0] = d0 * inv;
      dir[1] = d1 * inv;
      dir[2] = d2 * inv;
      o += 3;
      dir += 3;
    }
  }
}

void HouseScene::shade(const RayBatch& rays, const std::vector<RayHit>& hits,
                       ViewImage& image) const {
  std::size_t n = hits.size();
  image.rgb.assign(3 * n, 0);
  image.depth.assign(n, 0.0f);
  image.object.assign(n, -1);
  image.category.assign(n, -1);
  image.room.assign(n, -1);
  // A fixed light from above-front-right; |n.l| so both wall faces are lit.
  const float light[3] = {0.32f, 0.48f, 0.82f};
  for (std::size_t k = 0; k < n; ++k) {
    const RayHit& hit = hits[k];
    if (hit.triangle == kNoHit) continue;
    const Surface& s = surfaces_[hit.triangle];
    const float* o = &rays.origins[3 * k];
    const float* d = &rays.directions[3 * k];
    int room = s.room;
    std::array<float, 3> albedo = s.albedo;
    if (s.category == category_wall()) {
      // The wall face seen belongs to the room on the ray's side of the wall.
      float back = hit.t - 0.08f;
      room = room_at(house_, o[0] + back * d[0], o[1] + back * d[1]);
      if (room >= 0) albedo = albedo_of(house_.rooms[static_cast<std::size_t>(room)].wall_colour);
    }
    float nn = std::sqrt(hit.nx * hit.nx + hit.ny * hit.ny + hit.nz * hit.nz);
    float lambert = nn > 0 ? std::abs(hit.nx * light[0] + hit.ny * light[1] + hit.nz * light[2]) / nn
                           : 1.0f;
    float shade = (0.45f + 0.55f * lambert) / (1.0f + 0.04f * hit.t);
    for (int c = 0; c < 3; ++c)
      image.rgb[3 * k + c] =
          static_cast<std::uint8_t>(std::clamp(albedo[c] * shade * 255.0f + 0.5f, 0.0f, 255.0f));
    image.depth[k] = hit.t;
    image.object[k] = s.object;
    image.category[k] = s.category;
    image.room[k] = room;
  }
}

ViewImage HouseScene::render_view(const std::array<double, 3>& eye, double heading,
                                  double elevation, const CameraConfig& camera) const {
  RayBatch rays;
  view_rays(eye, heading, elevation, camera, rays);
  std::vector<RayHit> hits;
  caster_->intersect(rays, 1e3f, hits);
  ViewImage image;
  image.width = camera.width;
  image.height = camera.height;
  shade(rays, hits, image);
  return image;
}

std::vector<ViewImage> HouseScene::render_panorama(const std::array<double, 3>& eye,
                                                   const CameraConfig& camera) const {
  std::vector<ViewImage> views(geom::kViewCount);
  for (int v = 0; v < geom::kViewCount; ++v)
    views[static_cast<std::size_t>(v)] =
        render_view(eye, geom::view_heading(v), geom::view_elevation(v), camera);
  return views;
}

ViewImage HouseScene::render_equirect(const std::array<double, 3>& eye, int width,
                                      int height) const {
  ViewImage image;
  image.width = width;
  image.height = height;
  std::vector<std::uint8_t> rgb(3 * static_cast<std::size_t>(width * height));
  RayBatch rays;
  std::vector<RayHit> hits;
  ViewImage row_image;
  for (int j = 0; j < height; ++j) {
    rays.clear();
    double e = geom::kPi / 2 - geom::kPi * (j + 0.5) / height;
    for (int i = 0; i < width; ++i) {
      double h = geom::kTwoPi * (i + 0.5) / width;
      rays.add(static_cast<float>(eye[0]), static_cast<float>(eye[1]), static_cast<float>(eye[2]),
               static_cast<float>(std::sin(h) * std::cos(e)),
               static_cast<float>(std::cos(h) * std::cos(e)), static_cast<float>(std::sin(e)));
    }
    caster_->intersect(rays, 1e3f, hits);
    shade(rays, hits, row_image);
    std::copy(row_image.rgb.begin(), row_image.rgb.end(),
              rgb.begin() + 3 * static_cast<std::ptrdiff_t>(j) * width);
  }
  image.rgb = std::move(rgb);
  return image;
}

}  // namespace vln::world
