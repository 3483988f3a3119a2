#include "vln/world/ray_caster.hpp"

#include <embree3/rtcore.h>

#include <cmath>
#include <cstring>
#include <string>

#include "vln/core/error.hpp"

namespace vln::world {

struct RayCaster::Impl {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  std::size_t triangles = 0;
  ~Impl() {
    if (scene) rtcReleaseScene(scene);
    if (device) rtcReleaseDevice(device);
  }
};

namespace {
constexpr std::size_t kStreamChunk = 1024;  // rays per rtcIntersect1M call
}

RayCaster::RayCaster(const TriangleMesh& mesh) : impl_(std::make_unique<Impl>()) {
  VLN_CHECK(mesh.indices.size() % 3 == 0 && !mesh.indices.empty(), "empty or ragged mesh");
  impl_->device = rtcNewDevice("threads=1");
  VLN_CHECK(impl_->device != nullptr, "rtcNewDevice failed: " << rtcGetDeviceError(nullptr));
  impl_->scene = rtcNewScene(impl_->device);
  rtcSetSceneBuildQuality(impl_->scene, RTC_BUILD_QUALITY_HIGH);
  RTCGeometry geom = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_TRIANGLE);
  std::size_t nv = mesh.vertices.size() / 3, nt = mesh.indices.size() / 3;
  auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0,
                                                        RTC_FORMAT_FLOAT3, 3 * sizeof(float), nv));
  std::memcpy(v, mesh.vertices.data(), mesh.vertices.size() * sizeof(float));
  auto* idx = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
      geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), nt));
  std::memcpy(idx, mesh.indices.data(), mesh.indices.size() * sizeof(unsigned));
  rtcCommitGeometry(geom);
  rtcAttachGeometry(impl_->scene, geom);
  rtcReleaseGeometry(geom);
  rtcCommitScene(impl_->scene);
  VLN_CHECK(rtcGetDeviceError(impl_->device) == RTC_ERROR_NONE, "Embree scene build failed");
  impl_->triangles = nt;
}

RayCaster::~RayCaster() = default;

std::size_t RayCaster::triangle_count() const { return impl_->triangles; }

namespace {

void init_ray(RTCRayHit& rh, const float* o, const float* d, float t_far, unsigned id) {
  rh.ray.org_x = o[0];
  rh.ray.org_y = o[1];
  rh.ray.org_z = o[2];
  rh.ray.dir_x = d[0];
  rh.ray.dir_y = d[1];
  rh.ray.dir_z = d[2];
  rh.ray.tnear = 0.0f;
  rh.ray.tfar = t_far;
  rh.ray.time = 0.0f;
  rh.ray.mask = 0xFFFFFFFFu;
  rh.ray.id = id;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
}

void copy_hits(const RTCRayHit* buffer, std::size_t count, RayHit* out) {
  for (std::size_t k = 0; k < count; ++k) {
    const RTCRayHit& rh = buffer[k];
    if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) {
      out[k] = RayHit{};
      continue;
    }
    out[k].t = rh.ray.tfar;
    out[k].triangle = rh.hit.primID;
    out[k].nx = rh.hit.Ng_x;
    out[k].ny = rh.hit.Ng_y;
    out[k].nz = rh.hit.Ng_z;
  }
}

}  // namespace

void RayCaster::intersect(const RayBatch& rays, float t_far, std::vector<RayHit>& hits) const {
  std::size_t n = rays.size();
  hits.resize(n);  // every element is written below
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  RTCRayHit buffer[kStreamChunk];
  for (std::size_t begin = 0; begin < n; begin += kStreamChunk) {
    std::size_t count = std::min(kStreamChunk, n - begin);
    for (std::size_t k = 0; k < count; ++k)
      init_ray(buffer[k], &rays.origins[3 * (begin + k)], &rays.directions[3 * (begin + k)], t_far,
               static_cast<unsigned>(k));
    rtcIntersect1M(impl_->scene, &context, buffer, static_cast<unsigned>(count),
                   sizeof(RTCRayHit));
    copy_hits(buffer, count, hits.data() + begin);
  }
}

void RayCaster::intersect(const PinholeRays& rays, float t_far, std::vector<RayHit>& hits) const {
  const std::size_t n = rays.size(), width = rays.width();
  hits.resize(n);
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  RTCRayHit buffer[kStreamChunk];
  std::size_t column = 0, row = 0;
  for (std::size_t begin = 0; begin < n; begin += kStreamChunk) {
    std::size_t count = std::min(kStreamChunk, n - begin);
    for (std::size_t k = 0; k < count; ++k) {
      float d[3];
      rays.direction(column, row, d);
      init_ray(buffer[k], rays.origin.data(), d, t_far, static_cast<unsigned>(k));
      if (++column == width) {
        column = 0;
        ++row;
      }
    }
    rtcIntersect1M(impl_->scene, &context, buffer, static_cast<unsigned>(count),
                   sizeof(RTCRayHit));
    copy_hits(buffer, count, hits.data() + begin);
  }
}

void RayCaster::occluded(const RayBatch& rays, const std::vector<float>& t_far,
                         std::vector<bool>& blocked) const {
  std::size_t n = rays.size();
  VLN_CHECK(t_far.size() == n, "t_far size " << t_far.size() << " != rays " << n);
  blocked.assign(n, false);
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRay buffer[kStreamChunk];
  for (std::size_t begin = 0; begin < n; begin += kStreamChunk) {
    std::size_t count = std::min(kStreamChunk, n - begin);
    for (std::size_t k = 0; k < count; ++k) {
      const float* o = &rays.origins[3 * (begin + k)];
      const float* d = &rays.directions[3 * (begin + k)];
      RTCRay& r = buffer[k];
      r.org_x = o[0];
      r.org_y = o[1];
      r.org_z = o[2];
      r.dir_x = d[0];
      r.dir_y = d[1];
      r.dir_z = d[2];
      r.tnear = 0.0f;
      r.tfar = t_far[begin + k];
      r.time = 0.0f;
      r.mask = 0xFFFFFFFFu;
      r.id = static_cast<unsigned>(k);
      r.flags = 0;
    }
    rtcOccluded1M(impl_->scene, &context, buffer, static_cast<unsigned>(count), sizeof(RTCRay));
    // Embree marks an occluded ray by setting tfar to -inf.
    for (std::size_t k = 0; k < count; ++k) blocked[begin + k] = buffer[k].tfar < 0.0f;
  }
}

bool RayCaster::segment_blocked(const float a[3], const float b[3]) const {
  float d[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
  float len = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
  if (len <= 0) return false;
  RayBatch rays;
  rays.add(a[0], a[1], a[2], d[0] / len, d[1] / len, d[2] / len);
  std::vector<bool> blocked;
  occluded(rays, {len}, blocked);
  return blocked[0];
}

}  // namespace vln::world
