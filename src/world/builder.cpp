#include "vln/world/builder.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>

#include "preview.hpp"
#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/core/progress.hpp"
#include "vln/core/thread_pool.hpp"
#include "vln/data/episode.hpp"
#include "vln/data/features.hpp"
#include "vln/geom/angles.hpp"
#include "vln/graph/nav_graph.hpp"

namespace vln::world {
namespace {

const char* kSplits[4] = {"train", "val_seen", "val_unseen", "test"};

struct ScanResult {
  std::string scan;
  std::vector<graph::Panorama> panoramas;
  std::vector<std::string> viewpoint_ids;
  std::vector<float> features;                      // viewpoints x 36 x dim
  std::array<std::vector<data::R2RPath>, 4> paths;  // per split; path_id filled in later
  std::vector<data::R2RPath> aug_paths;             // no instructions; path_id filled in later
  std::size_t rays = 0;
};

// The one place that calls the community-format writers (graph, data modules).
void write_dataset_files(const std::string& out, const WorldConfig& config,
                         const std::vector<ScanResult>& results) {
  io::ensure_writable_dir(out + "/connectivity");
  io::ensure_writable_dir(out + "/features");
  std::string scans_txt;
  for (const ScanResult& r : results) {
    scans_txt += r.scan + "\n";
    io::write_file_atomic(out + "/connectivity/" + r.scan + "_connectivity.json",
                          graph::write_connectivity(r.panoramas));
  }
  io::write_file_atomic(out + "/scans.txt", scans_txt);
  io::write_file_atomic(out + "/connectivity/scans.txt", scans_txt);
  for (int s = 0; s < 4; ++s) {
    std::vector<data::R2RPath> split;
    for (const ScanResult& r : results)
      split.insert(split.end(), r.paths[static_cast<std::size_t>(s)].begin(),
                   r.paths[static_cast<std::size_t>(s)].end());
    io::write_file_atomic(data::split_file(out, kSplits[s]), data::write_r2r(split));
  }
  if (config.aug_paths_factor > 0) {
    std::vector<data::R2RPath> aug;
    for (const ScanResult& r : results)
      aug.insert(aug.end(), r.aug_paths.begin(), r.aug_paths.end());
    io::write_file_atomic(out + "/" + kAugPathsFile, data::write_r2r(aug));
  }
  data::FeatureStore store(config.features.dim);
  const std::size_t row = static_cast<std::size_t>(geom::kViewCount * config.features.dim);
  for (const ScanResult& r : results)
    for (std::size_t v = 0; v < r.viewpoint_ids.size(); ++v)
      store.add(r.scan, r.viewpoint_ids[v], r.features.data() + v * row);
  std::string tsv = out + "/features/" + config.feature_name + ".tsv";
  store.write_tsv_and_cache(tsv);
}

std::vector<int> distribute(int total, int parts) {
  std::vector<int> out(static_cast<std::size_t>(parts), parts ? total / parts : 0);
  for (int k = 0; k < (parts ? total % parts : 0); ++k) ++out[static_cast<std::size_t>(k)];
  return out;
}

// A sampled path in R2R form, without instructions.
data::R2RPath r2r_path(const std::string& scan, const NavGraph& graph, const SampledPath& sp) {
  data::R2RPath p;
  p.scan = scan;
  for (int node : sp.nodes) p.path.push_back(graph.viewpoints[static_cast<std::size_t>(node)].id);
  // R2R stores headings and distances with limited precision; round so the JSON is short.
  p.heading = std::round(sp.heading * 1e4) / 1e4;
  p.distance = std::round(sp.distance * 100) / 100;
  return p;
}

// Augmentation paths of a train scan: the train sampler and constraints (so the same length
// distribution) on an RNG stream of their own, leaving out the (start, goal) pairs the splits
// use (directed: the reverse route is another path, as in R2R).
void add_aug_paths(const WorldConfig& config, const NavGraph& graph,
                   const std::vector<SampledPath>& split_paths, std::size_t wanted, Rng& rng,
                   ScanResult& result) {
  std::set<std::pair<int, int>> taken;
  for (const SampledPath& sp : split_paths) taken.insert({sp.nodes.front(), sp.nodes.back()});
  for (const SampledPath& sp : sample_paths(graph, wanted, config.paths, rng, taken))
    result.aug_paths.push_back(r2r_path(result.scan, graph, sp));
  if (result.aug_paths.size() < wanted)
    VLN_WARN("scan " << result.scan << ": only " << result.aug_paths.size() << " of " << wanted
                     << " augmentation paths left after the splits' (start, goal) pairs");
}

// A house's lighting on a rendered image, each pixel clamped as the features' spatial grid
// clamps it (no change under r2r's gains of 1).
void light_image(ViewImage& image, const std::array<double, 3>& gains) {
  if (gains == std::array<double, 3>{1.0, 1.0, 1.0}) return;
  for (std::size_t k = 0; k < image.rgb.size(); ++k)
    image.rgb[k] =
        static_cast<std::uint8_t>(std::min(255.0, std::round(gains[k % 3] * image.rgb[k])));
}

ScanResult build_scan(const WorldConfig& config, std::size_t index, const std::string& scene_dir,
                      const std::array<int, 4>& path_counts) {
  ScanResult result;
  result.scan = scan_id(config.seed, index);
  Rng rng(scan_seed(config.seed, index));
  // Fork 6 comes after the others, so adding it left their streams (and files) unchanged.
  Rng house_rng = rng.fork(1), nav_rng = rng.fork(2), path_rng = rng.fork(3),
      text_rng = rng.fork(4), feature_rng_root = rng.fork(5), aug_rng = rng.fork(6);
  House house = generate_house(config.house, result.scan, house_rng);
  HouseScene scene(house);
  NavGraph graph = build_nav_graph(scene, config.nav, nav_rng);
  result.panoramas = graph.connectivity.panoramas();
  const std::size_t n = graph.viewpoints.size();

  FeatureExtractor extractor(config.features);
  std::vector<std::vector<ObjectSighting>> sightings(n);
  result.features.reserve(n * static_cast<std::size_t>(geom::kViewCount * config.features.dim));
  for (std::size_t v = 0; v < n; ++v) {
    result.viewpoint_ids.push_back(graph.viewpoints[v].id);
    std::vector<ViewImage> views =
        scene.render_panorama(graph.viewpoints[v].position, config.camera);
    result.rays +=
        static_cast<std::size_t>(geom::kViewCount * config.camera.width * config.camera.height);
    sightings[v] = sightings_from_panorama(views);
    Rng noise(feature_rng_root.engine()() ^ v);
    std::vector<float> f = extractor.extract(views, house, noise);
    result.features.insert(result.features.end(), f.begin(), f.end());
  }

  std::size_t wanted = 0;
  for (int c : path_counts) wanted += static_cast<std::size_t>(c);
  std::vector<SampledPath> sampled = sample_paths(graph, wanted, config.paths, path_rng);
  if (sampled.size() < wanted)
    VLN_WARN("scan " << result.scan << ": only " << sampled.size() << " of " << wanted
                     << " distinct paths satisfy the constraints");
  std::size_t next = 0;
  for (int s = 0; s < 4; ++s) {
    for (int k = 0; k < path_counts[static_cast<std::size_t>(s)] && next < sampled.size(); ++k) {
      const SampledPath& sp = sampled[next++];
      data::R2RPath p = r2r_path(result.scan, graph, sp);
      for (const Instruction& ins :
           generate_instructions(house, graph, sightings, sp, config.instructions_per_path,
                                 config.instructions, text_rng))
        p.instructions.push_back(ins.text);
      result.paths[static_cast<std::size_t>(s)].push_back(std::move(p));
    }
  }
  const std::size_t aug_wanted =
      static_cast<std::size_t>(path_counts[0]) * static_cast<std::size_t>(config.aug_paths_factor);
  if (aug_wanted > 0) add_aug_paths(config, graph, sampled, aug_wanted, aug_rng, result);

  // Scene description and previews.
  std::string dir = scene_dir + "/" + result.scan;
  io::ensure_writable_dir(dir);
  io::write_file_atomic(dir + "/scene.json", scene_to_json(house).dump(1) + "\n");
  write_map_png(dir + "/map.png", house, graph, config.map_pixels_per_metre);
  // Panoramas from the best-connected viewpoints (ties: lowest index).
  std::vector<std::size_t> order(n);
  for (std::size_t v = 0; v < n; ++v) order[v] = v;
  auto degree = [&](std::size_t v) { return graph.connectivity.neighbors(v).size(); };
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return degree(a) > degree(b); });
  for (int k = 0; k < config.preview_panoramas && static_cast<std::size_t>(k) < n; ++k) {
    const Viewpoint& vp = graph.viewpoints[order[static_cast<std::size_t>(k)]];
    ViewImage pano =
        scene.render_equirect(vp.position, config.preview_width, config.preview_width / 2);
    light_image(pano, house_light(config.features, house.scan_id));  // as the spatial grid sees it
    write_rgb_png(dir + "/pano_" + vp.id + ".png", pano);
    result.rays += static_cast<std::size_t>(config.preview_width * config.preview_width / 2);
  }
  return result;
}

// r2r_terse: the r2r world with instructions as incomplete as R2R's train split (issue 27,
// eval/plateau/instruction_profile.py): turn words per path turn 0.95 (r2r: 1.56) and about 26
// words per instruction (r2r: 34). Houses, graphs, paths and features are r2r's.
void name_turns_as_r2r_does(InstructionConfig& c) {
  c.sharp_turn_named = 0.45;
  c.slight_turn_named = 0.35;
  c.median_words = 25.0;
}

// r2r_styled: the r2r world with appearance that varies by house and features that keep where
// things are in a view (issue 27): each house's lighting (per-channel gains, sd 0.25 in log)
// and a 4 x 3 grid of mean colour and depth per view. Houses, graphs, paths and instructions
// are r2r's.
void light_houses_and_keep_layout(FeatureConfig& c) {
  c.house_light_sd = 0.25;
  c.spatial_columns = 4;
  c.spatial_rows = 3;
}

}  // namespace

std::vector<std::string> preset_names() {
  return {"tiny", "small", "r2r", "r2r_terse", "r2r_styled", "r2r_variants"};
}

WorldConfig preset_config(const std::string& name, std::uint64_t seed) {
  WorldConfig c;
  c.preset = name;
  c.seed = seed;
  if (name == "tiny") {
    c.train_scans = 4;
    c.val_unseen_scans = 1;
    c.test_scans = 1;
    c.train_paths = 48;
    c.val_seen_paths = 12;
    c.val_unseen_paths = 10;
    c.test_paths = 10;
    c.house.min_width = 10;
    c.house.max_width = 12;
    c.house.min_depth = 7.5;
    c.house.max_depth = 9.5;
    c.house.max_room_area = 20;
    c.preview_panoramas = 1;
    c.preview_width = 256;
  } else if (name == "small") {
    c.train_scans = 14;
    c.val_unseen_scans = 3;
    c.test_scans = 3;
    c.train_paths = 1000;
    c.val_seen_paths = 80;
    c.val_unseen_paths = 180;
    c.test_paths = 180;
    c.house.min_width = 12;
    c.house.max_width = 17;
    c.house.min_depth = 9;
    c.house.max_depth = 13;
  } else if (name == "r2r" || name == "r2r_terse" || name == "r2r_styled" ||
             name == "r2r_variants") {
    c.aug_paths_factor = 3;  // 14,025 paths, 5.7 MB (4x would be 7.6 MB)
    c.train_scans = 61;
    c.val_unseen_scans = 11;
    c.test_scans = 18;
    c.train_paths = 4675;
    c.val_seen_paths = 340;
    c.val_unseen_paths = 783;
    c.test_paths = 1391;
    c.house.min_width = 16;
    c.house.max_width = 27;
    c.house.min_depth = 11;
    c.house.max_depth = 18;
    if (name == "r2r_terse") name_turns_as_r2r_does(c.instructions);
    if (name == "r2r_styled") light_houses_and_keep_layout(c.features);
    if (name == "r2r_variants") {  // r2r_styled, and every object a model of its own
      light_houses_and_keep_layout(c.features);
      c.features.object_variant_dims = 32;
    }
  } else {
    throw DataError("--preset", "", "preset",
                    "unknown preset '" + name +
                        "' (expected tiny, small, r2r, r2r_terse, r2r_styled or r2r_variants)");
  }
  return c;
}

std::uint64_t scan_seed(std::uint64_t seed, std::size_t index) {
  return stable_hash("vln-world/" + std::to_string(seed) + "/" + std::to_string(index));
}

std::string scan_id(std::uint64_t seed, std::size_t index) {
  static const char kAlphabet[] = "0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz";
  std::uint64_t h = stable_hash("scan/" + std::to_string(seed) + "/" + std::to_string(index));
  std::string id;
  for (int k = 0; k < 9; ++k) {
    id += kAlphabet[h % 62];
    h /= 62;
  }
  // Two index digits keep ids unique within a world regardless of hash collisions.
  char suffix[8];
  std::snprintf(suffix, sizeof(suffix), "%02zu", index % 100);
  return id + suffix;
}

namespace {

// Which scan index goes to which split (0 train and val_seen, 2 val_unseen, 3 test): a seeded
// shuffle, so splits are not index ranges.
std::vector<int> scan_splits(const WorldConfig& config, std::size_t total) {
  std::vector<int> split_of(total);
  for (std::size_t i = 0; i < total; ++i)
    split_of[i] = i < static_cast<std::size_t>(config.train_scans)                             ? 0
                  : i < static_cast<std::size_t>(config.train_scans + config.val_unseen_scans) ? 2
                                                                                               : 3;
  Rng split_rng(stable_hash("splits/" + std::to_string(config.seed)));
  split_rng.shuffle(split_of);
  return split_of;
}

// Paths per scan and split: each split's paths spread over its scans (val_seen over train's).
std::vector<std::array<int, 4>> path_counts(const WorldConfig& config,
                                            const std::vector<int>& split_of) {
  std::array<std::vector<int>, 4> per_scan_counts;
  per_scan_counts[0] = distribute(config.train_paths, config.train_scans);
  per_scan_counts[1] = distribute(config.val_seen_paths, config.train_scans);
  per_scan_counts[2] = distribute(config.val_unseen_paths, config.val_unseen_scans);
  per_scan_counts[3] = distribute(config.test_paths, config.test_scans);
  std::vector<std::array<int, 4>> counts(split_of.size(), {0, 0, 0, 0});
  std::array<int, 4> seen{0, 0, 0, 0};
  for (std::size_t i = 0; i < split_of.size(); ++i) {
    int s = split_of[i];
    if (s == 0) {
      counts[i][0] = per_scan_counts[0][static_cast<std::size_t>(seen[0])];
      counts[i][1] = per_scan_counts[1][static_cast<std::size_t>(seen[0]++)];
    } else {
      counts[i][static_cast<std::size_t>(s)] =
          per_scan_counts[static_cast<std::size_t>(s)][static_cast<std::size_t>(seen[s]++)];
    }
  }
  return counts;
}

std::vector<ScanResult> build_scans(const WorldConfig& config, const std::string& scene_dir,
                                    const std::vector<std::array<int, 4>>& counts) {
  const std::size_t total = counts.size();
  std::vector<ScanResult> results(total);
  ProgressBar bar("world " + config.preset, static_cast<std::int64_t>(total), "scans",
                  config.progress);
  std::mutex bar_mutex;
  int threads = config.threads > 0 ? config.threads : default_num_threads();
  parallel_for(total, threads, [&](std::size_t i) {
    results[i] = build_scan(config, i, scene_dir, counts[i]);
    std::lock_guard<std::mutex> lock(bar_mutex);
    bar.tick(1, results[i].scan);
  });
  bar.finish();
  return results;
}

// path_ids: sequential over splits, then scans in index order; augmentation paths after every
// split's, so no path_id collides.
void number_paths(std::vector<ScanResult>& results) {
  std::int64_t next_id = 1;
  for (int s = 0; s < 4; ++s)
    for (ScanResult& r : results)
      for (data::R2RPath& p : r.paths[static_cast<std::size_t>(s)]) p.path_id = next_id++;
  for (ScanResult& r : results)
    for (data::R2RPath& p : r.aug_paths) p.path_id = next_id++;
}

BuildSummary summarise(const std::vector<ScanResult>& results) {
  BuildSummary summary;
  for (const ScanResult& r : results) {
    summary.viewpoints += r.viewpoint_ids.size();
    summary.rays += r.rays;
    summary.train_paths += r.paths[0].size();
    summary.val_seen_paths += r.paths[1].size();
    summary.val_unseen_paths += r.paths[2].size();
    summary.test_paths += r.paths[3].size();
    summary.aug_paths += r.aug_paths.size();
  }
  summary.scans = results.size();
  return summary;
}

void write_world_info(const std::string& out_dir, const WorldConfig& config,
                      const std::vector<int>& split_of, const std::vector<ScanResult>& results,
                      const BuildSummary& summary) {
  nlohmann::json info;
  info["generator"] = "vln_world";
  info["preset"] = config.preset;
  info["seed"] = config.seed;
  info["feature_dim"] = config.features.dim;
  info["feature_file"] = "features/" + config.feature_name + ".tsv";
  info["feature_render"] = {config.camera.width, config.camera.height};
  if (config.features.house_light_sd > 0 || config.features.spatial_columns > 0)
    info["feature_appearance"] = {
        {"house_light_sd", config.features.house_light_sd},
        {"spatial_grid", {config.features.spatial_columns, config.features.spatial_rows}}};
  info["scans"] = summary.scans;
  info["viewpoints"] = summary.viewpoints;
  nlohmann::json split_scans = nlohmann::json::object();
  for (int s : {0, 2, 3}) {
    nlohmann::json list = nlohmann::json::array();
    for (std::size_t i = 0; i < results.size(); ++i)
      if (split_of[i] == s) list.push_back(results[i].scan);
    split_scans[s == 0 ? "train_and_val_seen" : kSplits[s]] = list;
  }
  info["split_scans"] = split_scans;
  info["paths"] = {{"train", summary.train_paths},
                   {"val_seen", summary.val_seen_paths},
                   {"val_unseen", summary.val_unseen_paths},
                   {"test", summary.test_paths}};
  info["aug_paths"] = {{"factor", config.aug_paths_factor}, {"paths", summary.aug_paths}};
  if (config.aug_paths_factor > 0) info["aug_paths"]["file"] = kAugPathsFile;
  io::write_file_atomic(out_dir + "/world.json", info.dump(2) + "\n");
}

}  // namespace

BuildSummary build_world(const WorldConfig& config, const std::string& out_dir) {
  auto t0 = std::chrono::steady_clock::now();
  if (config.train_scans < 1 || config.val_unseen_scans < 0 || config.test_scans < 0)
    throw DataError("world config", "", "scans", "need at least one train scan");
  if (config.features.dim < 1 || config.features.dim > 512)
    throw DataError("world config", "", "features.dim", "expected 1..512");
  if (config.aug_paths_factor < 0)
    throw DataError("world config", "", "aug_paths_factor", "expected >= 0");
  io::ensure_writable_dir(out_dir);
  const std::string scene_dir = out_dir + "/scenes";
  io::ensure_writable_dir(scene_dir);

  const std::size_t total =
      static_cast<std::size_t>(config.train_scans + config.val_unseen_scans + config.test_scans);
  const std::vector<int> split_of = scan_splits(config, total);
  std::vector<ScanResult> results = build_scans(config, scene_dir, path_counts(config, split_of));
  number_paths(results);
  BuildSummary summary = summarise(results);
  write_dataset_files(out_dir, config, results);
  write_world_info(out_dir, config, split_of, results, summary);
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return summary;
}

}  // namespace vln::world
