// Synthetic world: panorama renderer throughput versus a bare Embree loop casting the same
// rays on the same scene (the limit). Both are timed side by side in one benchmark run, so the
// ratio counter compares like with like.
#include <benchmark/benchmark.h>
#include <embree3/rtcore.h>

#include <chrono>
#include <cstring>
#include <ctime>

#include "vln/geom/angles.hpp"
#include "vln/world/navigation.hpp"
#include "vln/world/render.hpp"

namespace {

using namespace vln::world;

// Thread CPU time (s): the machine is shared, so wall time would mostly measure the others.
double cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

House bench_house() {
  vln::Rng rng(42);
  return generate_house(HouseConfig{}, "bench", rng);
}
NavGraph bench_graph(const HouseScene& scene) {
  vln::Rng nav(43);
  return build_nav_graph(scene, NavConfig{}, nav);
}
struct BenchScene {
  House house = bench_house();
  std::unique_ptr<HouseScene> scene = std::make_unique<HouseScene>(house);
  NavGraph graph = bench_graph(*scene);
};
BenchScene& bench_scene() {
  static BenchScene s;
  return s;
}

// Bare Embree on the same mesh: one device, the same build quality, pre-generated rays,
// rtcIntersect1M over coherent chunks of 1024 rays, no shading or labelling.
struct BareEmbree {
  RTCDevice device;
  RTCScene scene;
  explicit BareEmbree(const TriangleMesh& mesh) {
    device = rtcNewDevice("threads=1");
    scene = rtcNewScene(device);
    rtcSetSceneBuildQuality(scene, RTC_BUILD_QUALITY_HIGH);
    RTCGeometry g = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
    auto* v =
        static_cast<float*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                    3 * sizeof(float), mesh.vertices.size() / 3));
    std::memcpy(v, mesh.vertices.data(), mesh.vertices.size() * sizeof(float));
    auto* idx = static_cast<unsigned*>(
        rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned),
                                mesh.triangle_count()));
    std::memcpy(idx, mesh.indices.data(), mesh.indices.size() * sizeof(unsigned));
    rtcCommitGeometry(g);
    rtcAttachGeometry(scene, g);
    rtcReleaseGeometry(g);
    rtcCommitScene(scene);
  }
  ~BareEmbree() {
    rtcReleaseScene(scene);
    rtcReleaseDevice(device);
  }
  // Casts all rays; returns a checksum so the work cannot be optimised away.
  unsigned cast(std::vector<RTCRayHit>& rays) const {
    RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
    unsigned sum = 0;
    for (std::size_t b = 0; b < rays.size(); b += 1024) {
      unsigned n = static_cast<unsigned>(std::min<std::size_t>(1024, rays.size() - b));
      rtcIntersect1M(scene, &ctx, rays.data() + b, n, sizeof(RTCRayHit));
      for (unsigned k = 0; k < n; ++k) sum += rays[b + k].hit.primID;
    }
    return sum;
  }
};

// The rays of all 36 views of a set of viewpoints, as the renderer generates them.
std::vector<RTCRayHit> make_rays(const BenchScene& s, const CameraConfig& cam,
                                 std::size_t viewpoints) {
  std::vector<RTCRayHit> out;
  RayBatch batch;
  for (std::size_t v = 0; v < viewpoints; ++v)
    for (int view = 0; view < vln::geom::kViewCount; ++view) {
      HouseScene::view_rays(s.graph.viewpoints[v].position, vln::geom::view_heading(view),
                            vln::geom::view_elevation(view), cam, batch);
      for (std::size_t k = 0; k < batch.size(); ++k) {
        RTCRayHit r{};
        r.ray.org_x = batch.origins[3 * k];
        r.ray.org_y = batch.origins[3 * k + 1];
        r.ray.org_z = batch.origins[3 * k + 2];
        r.ray.dir_x = batch.directions[3 * k];
        r.ray.dir_y = batch.directions[3 * k + 1];
        r.ray.dir_z = batch.directions[3 * k + 2];
        r.ray.tfar = 1e3f;
        r.ray.mask = 0xFFFFFFFFu;
        r.hit.geomID = RTC_INVALID_GEOMETRY_ID;
        out.push_back(r);
      }
    }
  return out;
}

void BM_WorldPanoramaVsBareEmbree(benchmark::State& state) {
  BenchScene& s = bench_scene();
  CameraConfig cam;
  cam.width = static_cast<int>(state.range(0));
  cam.height = cam.width * 3 / 4;
  const std::size_t viewpoints = std::min<std::size_t>(8, s.graph.viewpoints.size());
  const std::vector<RTCRayHit> template_rays = make_rays(s, cam, viewpoints);
  BareEmbree bare(s.scene->mesh());
  double renderer_s = 0, bare_s = 0;
  std::size_t rays = 0;
  unsigned checksum = 0;
  for (auto _ : state) {
    double t0 = cpu_seconds();
    for (std::size_t v = 0; v < viewpoints; ++v) {
      auto views = s.scene->render_panorama(s.graph.viewpoints[v].position, cam);
      benchmark::DoNotOptimize(views.data());
    }
    double t1 = cpu_seconds();
    std::vector<RTCRayHit> copy = template_rays;  // fresh tfar/hit fields, not timed
    double t2 = cpu_seconds();
    checksum += bare.cast(copy);
    double t3 = cpu_seconds();
    renderer_s += t1 - t0;
    bare_s += t3 - t2;
    rays += template_rays.size();
  }
  benchmark::DoNotOptimize(checksum);
  state.counters["renderer_rays_per_s"] = static_cast<double>(rays) / renderer_s;
  state.counters["bare_embree_rays_per_s"] = static_cast<double>(rays) / bare_s;
  state.counters["ratio_renderer_over_bare"] = bare_s / renderer_s;
  state.counters["rays"] =
      benchmark::Counter(static_cast<double>(rays), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_WorldPanoramaVsBareEmbree)
    ->Arg(32)
    ->Arg(64)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

void BM_WorldScanBuild(benchmark::State& state) {
  // House + scene + navigation graph of one default-sized scan (no rendering).
  std::uint64_t seed = 1;
  for (auto _ : state) {
    vln::Rng rng(seed++);
    House h = generate_house(HouseConfig{}, "bench", rng);
    HouseScene scene(h);
    vln::Rng nav(seed);
    NavGraph g = build_nav_graph(scene, NavConfig{}, nav);
    benchmark::DoNotOptimize(g.viewpoints.data());
  }
  state.counters["scans"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_WorldScanBuild)->Unit(benchmark::kMillisecond);

}  // namespace
