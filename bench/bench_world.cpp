// Synthetic world: panorama renderer throughput versus bare ray casting of the same rays on the
// same scene (the limit): RayCaster::intersect on pre-generated rays, no shading or labelling.
// Both are timed side by side in one benchmark run, so the ratio compares like with like. Only
// the world module's public API is used; Embree stays behind RayCaster.
#include <benchmark/benchmark.h>

#include <chrono>
#include <ctime>

#include "vln/geom/angles.hpp"
#include "vln/world/navigation.hpp"
#include "vln/world/ray_caster.hpp"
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

// The rays of all 36 views of a set of viewpoints, as the renderer generates them, in one batch
// (RayCaster casts it in coherent chunks of 1024 rays).
RayBatch make_rays(const BenchScene& s, const CameraConfig& cam, std::size_t viewpoints) {
  RayBatch out, view;
  for (std::size_t v = 0; v < viewpoints; ++v)
    for (int index = 0; index < vln::geom::kViewCount; ++index) {
      HouseScene::view_rays(s.graph.viewpoints[v].position, vln::geom::view_heading(index),
                            vln::geom::view_elevation(index), cam, view);
      out.origins.insert(out.origins.end(), view.origins.begin(), view.origins.end());
      out.directions.insert(out.directions.end(), view.directions.begin(), view.directions.end());
    }
  return out;
}

// Casts all rays; returns a checksum so the work cannot be optimised away.
unsigned cast_bare(const RayCaster& caster, const RayBatch& rays, std::vector<RayHit>& hits) {
  caster.intersect(rays, 1e3f, hits);
  unsigned sum = 0;
  for (const RayHit& h : hits) sum += h.triangle;
  return sum;
}

void BM_WorldPanoramaVsBareCasting(benchmark::State& state) {
  BenchScene& s = bench_scene();
  CameraConfig cam;
  cam.width = static_cast<int>(state.range(0));
  cam.height = cam.width * 3 / 4;
  const std::size_t viewpoints = std::min<std::size_t>(8, s.graph.viewpoints.size());
  const RayBatch rays = make_rays(s, cam, viewpoints);
  const RayCaster bare(s.scene->mesh());  // built as the renderer's: one thread, high quality
  std::vector<RayHit> hits;
  cast_bare(bare, rays, hits);  // untimed: allocates and touches the hit buffer once
  double renderer_s = 0, bare_s = 0;
  std::size_t cast = 0;
  unsigned checksum = 0;
  for (auto _ : state) {
    double t0 = cpu_seconds();
    for (std::size_t v = 0; v < viewpoints; ++v) {
      auto views = s.scene->render_panorama(s.graph.viewpoints[v].position, cam);
      benchmark::DoNotOptimize(views.data());
    }
    double t1 = cpu_seconds();
    checksum += cast_bare(bare, rays, hits);
    double t2 = cpu_seconds();
    renderer_s += t1 - t0;
    bare_s += t2 - t1;
    cast += rays.size();
  }
  benchmark::DoNotOptimize(checksum);
  state.counters["renderer_rays_per_s"] = static_cast<double>(cast) / renderer_s;
  state.counters["bare_rays_per_s"] = static_cast<double>(cast) / bare_s;
  state.counters["ratio_renderer_over_bare"] = bare_s / renderer_s;
  state.counters["rays"] =
      benchmark::Counter(static_cast<double>(cast), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_WorldPanoramaVsBareCasting)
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
