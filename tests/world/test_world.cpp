// Tests of the synthetic world on the tiny preset: determinism, graph properties, shortest
// paths, features and their TSV round trip, instruction grounding, splits, error handling.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <regex>
#include <set>
#include <sstream>
#include <tuple>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/data/dataset.hpp"
#include "vln/data/episode.hpp"
#include "vln/data/features.hpp"
#include "vln/geom/angles.hpp"
#include "vln/graph/nav_graph.hpp"
#include "vln/world/builder.hpp"

namespace fs = std::filesystem;
using namespace vln;
using namespace vln::world;

namespace {

std::string temp_root() {
  static std::string root = [] {
    std::string dir =
        (fs::temp_directory_path() / ("vln_world_test_" + std::to_string(::getpid()))).string();
    fs::create_directories(dir);
    return dir;
  }();
  return root;
}

WorldConfig quiet_tiny(std::uint64_t seed) {
  WorldConfig c = preset_config("tiny", seed);
  c.progress = false;
  c.threads = 2;
  return c;
}

// Built once for the whole suite: seed 7 twice (determinism), seed 8 once.
const std::string& world_a() {
  static std::string dir = [] {
    log::set_level(log::Level::Error);
    std::string d = temp_root() + "/a";
    build_world(quiet_tiny(7), d);
    return d;
  }();
  return dir;
}

std::map<std::string, std::string> files_of(const std::string& dir) {
  std::map<std::string, std::string> out;
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    if (!entry.is_regular_file()) continue;
    std::string rel = fs::relative(entry.path(), dir).string();
    out[rel] = io::read_file(entry.path().string());
  }
  return out;
}

std::vector<data::R2RPath> split(const std::string& dir, const std::string& name) {
  return data::read_r2r(data::split_file(dir, name));
}

}  // namespace

TEST(WorldDeterminism, SameSeedGivesByteIdenticalFiles) {
  std::string b = temp_root() + "/b";
  WorldConfig c = quiet_tiny(7);
  c.threads = 1;  // a different thread count must not change anything
  build_world(c, b);
  auto fa = files_of(world_a()), fb = files_of(b);
  ASSERT_GT(fa.size(), 20u);
  ASSERT_EQ(fa.size(), fb.size());
  for (const auto& [name, bytes] : fa) {
    ASSERT_TRUE(fb.count(name)) << name;
    EXPECT_TRUE(bytes == fb[name]) << name << " differs";
  }
  EXPECT_TRUE(fa.count("features/synthetic.tsv"));
  EXPECT_TRUE(fs::exists(b + "/features/synthetic.tsv.cache"));
}

TEST(WorldDeterminism, DifferentSeedDiffers) {
  std::string c = temp_root() + "/c";
  build_world(quiet_tiny(8), c);
  EXPECT_NE(io::read_file(world_a() + "/scans.txt"), io::read_file(c + "/scans.txt"));
  EXPECT_NE(io::read_file(world_a() + "/R2R_train.json"), io::read_file(c + "/R2R_train.json"));
  EXPECT_NE(io::read_file(world_a() + "/" + kAugPathsFile), io::read_file(c + "/" + kAugPathsFile));
  EXPECT_NE(scan_id(7, 0), scan_id(8, 0));
  EXPECT_NE(scan_seed(7, 0), scan_seed(7, 1));
}

TEST(WorldGraph, ConnectedWithMatterportLikeEdges) {
  graph::NavGraphSet set(world_a() + "/connectivity");
  ASSERT_EQ(set.scans().size(), 6u);
  double length_sum = 0;
  std::size_t edges = 0;
  for (const std::string& scan : set.scans()) {
    const graph::ScanGraph& g = set.scan(scan);
    ASSERT_GE(g.size(), 5u) << scan;
    for (std::size_t i = 0; i < g.size(); ++i) {
      EXPECT_TRUE(std::isfinite(g.distance(0, i))) << scan << " viewpoint " << i << " unreachable";
      EXPECT_EQ(g.id(i).size(), 32u);
      // Camera about 1.5 m above the floor (z = 0); pose rotation is the identity.
      EXPECT_GE(g.position(i).z, 1.45);
      EXPECT_LE(g.position(i).z, 1.6);
      EXPECT_DOUBLE_EQ(g.panorama(i).pose[0], 1.0);
      EXPECT_DOUBLE_EQ(*g.panorama(i).height, g.position(i).z);
      ASSERT_EQ(g.panorama(i).visible.size(), g.size());
      for (std::uint32_t j : g.neighbors(i)) {
        EXPECT_LE(g.edge_length(i, j), NavConfig{}.max_edge + 1e-9);
        // An unobstructed straight segment is also a line of sight.
        EXPECT_TRUE(g.panorama(i).visible[j]) << scan << " " << i << "-" << j;
      }
    }
    edges += g.edge_count();
    for (std::size_t i = 0; i < g.size(); ++i)
      for (std::uint32_t j : g.neighbors(i))
        if (j > i) length_sum += g.edge_length(i, j);
  }
  double mean = length_sum / static_cast<double>(edges);
  EXPECT_GT(mean, 1.5);
  EXPECT_LT(mean, 3.0);
}

// Pairs (i -> k, i -> j) with k nearer, within `degrees` of j's direction and linked to j: j
// hides behind k, and the low-level teacher's forward would take k.
std::size_t behind_pairs(const std::string& connectivity, double degrees) {
  graph::NavGraphSet set(connectivity);
  std::size_t count = 0;
  for (const std::string& scan : set.scans()) {
    const graph::ScanGraph& g = set.scan(scan);
    auto direction = [&](std::size_t from, std::size_t to) {
      return geom::heading_of_direction(g.position(to).x - g.position(from).x,
                                        g.position(to).y - g.position(from).y);
    };
    for (std::size_t i = 0; i < g.size(); ++i)
      for (std::uint32_t j : g.neighbors(i))
        for (std::uint32_t k : g.neighbors(i))
          count += k != j && g.adjacent(k, j) && g.edge_length(i, k) < g.edge_length(i, j) &&
                   std::abs(geom::wrap_to_pi(direction(i, j) - direction(i, k))) <
                       geom::deg2rad(degrees);
  }
  return count;
}

TEST(WorldGraph, NoNeighbourHidesBehindANearerOne) {
  EXPECT_EQ(behind_pairs(world_a() + "/connectivity", NavConfig{}.behind_neighbor_deg), 0u);
  // Without the rule the same houses have such pairs, and the rule removes edges only.
  WorldConfig off = quiet_tiny(7);
  off.nav.behind_neighbor_deg = 0;
  const std::string dir = temp_root() + "/behind_off";
  build_world(off, dir);
  EXPECT_GT(behind_pairs(dir + "/connectivity", NavConfig{}.behind_neighbor_deg), 0u);
  const auto with_rule = graph_stats(world_a() + "/connectivity");
  const auto without = graph_stats(dir + "/connectivity");
  EXPECT_EQ(with_rule.viewpoints, without.viewpoints);
  EXPECT_LT(with_rule.edges, without.edges);
  EXPECT_LT(with_rule.aligned_neighbor_pairs, without.aligned_neighbor_pairs);
  EXPECT_EQ(with_rule.connected_scans, with_rule.scans);
}

TEST(WorldEpisodes, EveryPathIsAShortestPath) {
  graph::NavGraphSet set(world_a() + "/connectivity");
  std::size_t checked = 0;
  for (const char* name : {"train", "val_seen", "val_unseen", "test"}) {
    for (const data::R2RPath& p : split(world_a(), name)) {
      const graph::ScanGraph& g = set.scan(p.scan);
      ASSERT_GE(p.path.size(), 4u);
      ASSERT_LE(p.path.size(), 7u);
      double along = 0;
      for (std::size_t k = 0; k + 1 < p.path.size(); ++k) {
        std::size_t a = g.index_or_throw(p.path[k]), b = g.index_or_throw(p.path[k + 1]);
        ASSERT_TRUE(g.adjacent(a, b)) << "path " << p.path_id << " step " << k;
        along += g.edge_length(a, b);
      }
      double shortest =
          g.distance(g.index_or_throw(p.path.front()), g.index_or_throw(p.path.back()));
      EXPECT_NEAR(along, shortest, 1e-9) << "path " << p.path_id;
      EXPECT_NEAR(p.distance, along, 0.006);
      EXPECT_GE(along, 5.0);
      EXPECT_LE(along, 20.0);
      EXPECT_GE(p.heading, 0.0);
      EXPECT_LT(p.heading, geom::kTwoPi);
      ASSERT_EQ(p.instructions.size(), 3u);
      for (const std::string& s : p.instructions) EXPECT_GT(s.size(), 20u);
      ++checked;
    }
  }
  EXPECT_GT(checked, 50u);
}

TEST(WorldEpisodes, PathDistancesAreTheEvaluatorsBitForBit) {
  // Paths are sampled on the graph module's ScanGraph, the one the evaluator scores with: a
  // path's distance is its Dijkstra distance there (edge lengths summed from the start with
  // CPython's pow arithmetic), bit for bit, and its nodes are ScanGraph's shortest path. A
  // private graph with sqrt edge lengths gave other bits on some paths.
  // An r2r-sized house (seed found by search) with paths where sqrt and pow disagree.
  Rng rng(10), nav_rng(11), path_rng(12);
  House house = generate_house(preset_config("r2r", 1).house, "unit", rng);
  HouseScene scene(house);
  const NavGraph graph = build_nav_graph(scene, NavConfig{}, nav_rng);
  const graph::ScanGraph& g = graph.connectivity;
  ASSERT_EQ(g.size(), graph.viewpoints.size());
  const std::vector<SampledPath> paths = sample_paths(graph, 100000, PathConstraints{}, path_rng);
  ASSERT_GT(paths.size(), 3000u);
  auto sqrt_length = [&](std::size_t a, std::size_t b) {
    const graph::Position &p = g.position(a), &q = g.position(b);
    return std::sqrt((p.x - q.x) * (p.x - q.x) + (p.y - q.y) * (p.y - q.y) +
                     (p.z - q.z) * (p.z - q.z));
  };
  std::size_t formulas_differ = 0;
  for (const SampledPath& p : paths) {
    const std::size_t start = static_cast<std::size_t>(p.nodes.front());
    const std::size_t goal = static_cast<std::size_t>(p.nodes.back());
    double along = 0, along_sqrt = 0;
    for (std::size_t k = 0; k + 1 < p.nodes.size(); ++k) {
      const std::size_t a = static_cast<std::size_t>(p.nodes[k]),
                        b = static_cast<std::size_t>(p.nodes[k + 1]);
      ASSERT_TRUE(g.adjacent(a, b));
      along += g.edge_length(a, b);
      along_sqrt += sqrt_length(a, b);
    }
    EXPECT_EQ(p.distance, along);
    EXPECT_EQ(p.distance, g.distance(start, goal));
    std::vector<std::uint32_t> walk = g.shortest_path(goal, start);
    std::reverse(walk.begin(), walk.end());
    EXPECT_EQ(std::vector<int>(walk.begin(), walk.end()), p.nodes);
    formulas_differ += along_sqrt != along;
  }
  // The house must have paths where the two formulas disagree, or this test cannot tell them
  // apart.
  EXPECT_GT(formulas_differ, 0u) << paths.size() << " paths";
}

TEST(WorldSplits, DisjointLikeR2R) {
  std::map<std::string, std::set<std::string>> scans;
  std::set<std::int64_t> ids;
  std::set<std::pair<std::string, std::string>> train_pairs;
  for (const char* name : {"train", "val_seen", "val_unseen", "test"}) {
    auto paths = split(world_a(), name);
    EXPECT_FALSE(paths.empty()) << name;
    for (const auto& p : paths) {
      scans[name].insert(p.scan);
      EXPECT_TRUE(ids.insert(p.path_id).second) << "duplicate path_id " << p.path_id;
      auto key = std::make_pair(p.path.front(), p.path.back());
      if (std::string(name) == "train") train_pairs.insert(key);
      if (std::string(name) == "val_seen") {
        EXPECT_FALSE(train_pairs.count(key));
      }
    }
  }
  for (const auto& s : scans["val_seen"]) EXPECT_TRUE(scans["train"].count(s)) << s;
  for (const char* unseen : {"val_unseen", "test"})
    for (const auto& s : scans[unseen]) {
      EXPECT_FALSE(scans["train"].count(s)) << unseen << " scan " << s << " is trained on";
      EXPECT_FALSE(scans["val_seen"].count(s));
    }
  for (const auto& s : scans["val_unseen"]) EXPECT_FALSE(scans["test"].count(s));
  EXPECT_EQ(scans["train"].size(), 4u);
}

// R2R_aug_paths.json (the speaker's augmentation paths); SameSeedGivesByteIdenticalFiles and
// DifferentSeedDiffers cover its determinism.
TEST(WorldAugPaths, ShortestPathsOnTrainScansLikeTrainsWithoutInstructions) {
  const auto info = nlohmann::json::parse(io::read_file(world_a() + "/world.json"));
  const auto aug = data::read_r2r(world_a() + "/" + kAugPathsFile);
  EXPECT_EQ(aug.size(), 4u * 48u);  // aug_paths_factor 4 x 48 train paths (tiny)
  EXPECT_EQ(info["aug_paths"]["paths"].get<std::size_t>(), aug.size());
  EXPECT_EQ(info["aug_paths"]["file"], kAugPathsFile);
  std::set<std::string> train_scans;
  for (const auto& scan : info["split_scans"]["train_and_val_seen"]) train_scans.insert(scan);
  ASSERT_EQ(train_scans.size(), 4u);
  std::set<std::int64_t> ids;
  std::set<std::tuple<std::string, std::string, std::string>> split_pairs, aug_pairs;
  for (const char* name : {"train", "val_seen", "val_unseen", "test"})
    for (const auto& p : split(world_a(), name)) {
      ids.insert(p.path_id);
      split_pairs.insert({p.scan, p.path.front(), p.path.back()});
    }
  graph::NavGraphSet set(world_a() + "/connectivity");
  auto edges_and_metres = [](const std::vector<data::R2RPath>& paths) {
    double edges = 0, metres = 0;
    for (const auto& p : paths) {
      edges += static_cast<double>(p.path.size() - 1);
      metres += p.distance;
    }
    return std::make_pair(edges / static_cast<double>(paths.size()),
                          metres / static_cast<double>(paths.size()));
  };
  std::set<std::string> aug_scans;
  for (const data::R2RPath& p : aug) {
    EXPECT_TRUE(train_scans.count(p.scan)) << "path " << p.path_id << " on scan " << p.scan;
    aug_scans.insert(p.scan);
    EXPECT_TRUE(ids.insert(p.path_id).second) << "path_id " << p.path_id << " is taken";
    EXPECT_TRUE(p.instructions.empty());
    const auto pair = std::make_tuple(p.scan, p.path.front(), p.path.back());
    EXPECT_FALSE(split_pairs.count(pair)) << "path " << p.path_id << " repeats a split's pair";
    EXPECT_TRUE(aug_pairs.insert(pair).second) << "path " << p.path_id << " repeats a pair";
    const graph::ScanGraph& g = set.scan(p.scan);
    ASSERT_GE(p.path.size(), 4u);
    ASSERT_LE(p.path.size(), 7u);
    double along = 0;
    for (std::size_t k = 0; k + 1 < p.path.size(); ++k) {
      const std::size_t a = g.index_or_throw(p.path[k]), b = g.index_or_throw(p.path[k + 1]);
      ASSERT_TRUE(g.adjacent(a, b)) << "path " << p.path_id << " step " << k;
      along += g.edge_length(a, b);
    }
    EXPECT_NEAR(along,
                g.distance(g.index_or_throw(p.path.front()), g.index_or_throw(p.path.back())), 1e-9)
        << "path " << p.path_id;
    EXPECT_NEAR(p.distance, along, 0.006);
    EXPECT_GE(along, 5.0);
    EXPECT_LE(along, 20.0);
    EXPECT_GE(p.heading, 0.0);
    EXPECT_LT(p.heading, geom::kTwoPi);
  }
  EXPECT_EQ(aug_scans, train_scans);
  // The train sampler's distribution: mean edges and metres close to train's.
  const auto [aug_edges, aug_metres] = edges_and_metres(aug);
  const auto [train_edges, train_metres] = edges_and_metres(split(world_a(), "train"));
  std::cout << "edges " << aug_edges << " (train " << train_edges << "), metres " << aug_metres
            << " (train " << train_metres << ")\n";
  EXPECT_NEAR(aug_edges, train_edges, 0.5);
  EXPECT_NEAR(aug_metres, train_metres, 1.5);
  // A dataset reads the file as split "aug_paths": paths, no episodes.
  data::Dataset dataset(world_a());
  EXPECT_EQ(dataset.load_split(kAugPathsSplit).size(), aug.size());
  EXPECT_TRUE(dataset.load_episodes(kAugPathsSplit).empty());
}

TEST(WorldAugPaths, OtherFilesAreTheSameWithoutThem) {
  const std::string dir = temp_root() + "/no_aug";
  WorldConfig c = quiet_tiny(7);
  c.aug_paths_factor = 0;
  build_world(c, dir);
  EXPECT_FALSE(fs::exists(dir + "/" + kAugPathsFile));
  auto with = files_of(world_a()), without = files_of(dir);
  ASSERT_EQ(with.size(), without.size() + 1);
  for (const auto& [name, bytes] : without) {
    if (name == "world.json") continue;
    ASSERT_TRUE(with.count(name)) << name;
    EXPECT_TRUE(bytes == with[name]) << name << " differs";
  }
  // world.json differs in the augmentation record only.
  auto info_with = nlohmann::json::parse(with["world.json"]);
  auto info_without = nlohmann::json::parse(without["world.json"]);
  EXPECT_EQ(info_without["aug_paths"]["paths"], 0);
  info_with.erase("aug_paths");
  info_without.erase("aug_paths");
  EXPECT_EQ(info_with, info_without);
  c.aug_paths_factor = -1;
  EXPECT_THROW(build_world(c, temp_root() + "/bad_aug"), DataError);
}

TEST(WorldFeatures, ShapesAndTsvRoundTrip) {
  std::string tsv = world_a() + "/features/synthetic.tsv";
  data::FeatureStore store = data::FeatureStore::read_tsv(tsv, /*use_cache=*/false);
  EXPECT_EQ(store.dim(), 128);
  EXPECT_EQ(store.header.image_w, 640);
  EXPECT_EQ(store.header.image_h, 480);
  EXPECT_EQ(store.header.vfov, 60);
  graph::NavGraphSet set(world_a() + "/connectivity");
  std::size_t viewpoints = 0;
  for (const std::string& scan : set.scans()) {
    const graph::ScanGraph& g = set.scan(scan);
    viewpoints += g.size();
    for (std::size_t i = 0; i < g.size(); ++i) {
      const float* f = store.find(scan, g.id(i));
      ASSERT_NE(f, nullptr) << scan << "_" << g.id(i);
      double norm = 0;
      for (int k = 0; k < 36 * 128; ++k) {
        ASSERT_TRUE(std::isfinite(f[k]));
        ASSERT_GE(f[k], 0.0f);  // ReLU output, like pooled CNN activations
        norm += f[k] * f[k];
      }
      EXPECT_GT(norm, 1.0);
    }
  }
  EXPECT_EQ(store.size(), viewpoints);
  // Byte-identical TSV round trip, and the cache loads the same values.
  EXPECT_TRUE(store.to_tsv() == io::read_file(tsv));
  data::FeatureStore cached = data::FeatureStore::read_cache(data::FeatureStore::cache_path(tsv));
  ASSERT_EQ(cached.size(), store.size());
  EXPECT_EQ(0, std::memcmp(cached.row(0), store.row(0), 36 * 128 * sizeof(float)));
}

TEST(WorldFeatures, ViewsDifferAndCarryContent) {
  // Different headings of one panorama see different things; the descriptor's category
  // fractions sum to one (every pixel hits something inside a closed house).
  Rng rng(3);
  HouseConfig hc;
  House house = generate_house(hc, "unit", rng);
  HouseScene scene(house);
  NavConfig nc;
  Rng nav_rng(4);
  NavGraph g = build_nav_graph(scene, nc, nav_rng);
  CameraConfig cam;
  auto views = scene.render_panorama(g.viewpoints[0].position, cam);
  ASSERT_EQ(views.size(), 36u);
  std::vector<float> d0 = view_descriptor(views[12], house), d6 = view_descriptor(views[18], house);
  double sum = 0;
  for (int c = 0; c < category_count(); ++c)
    sum += d0[static_cast<std::size_t>(c)] * d0[static_cast<std::size_t>(c)];
  EXPECT_NEAR(sum, 1.0, 1e-5);
  EXPECT_NE(d0, d6);
  // Looking down (row 0) sees more floor than looking up (row 2), which sees ceiling.
  auto frac = [&](const ViewImage& v, int cat) {
    return std::count(v.category.begin(), v.category.end(), cat) /
           static_cast<double>(v.category.size());
  };
  EXPECT_GT(frac(views[0], category_floor()), frac(views[24], category_floor()));
  EXPECT_GT(frac(views[24], category_ceiling()), frac(views[0], category_ceiling()));
}

// A generated house and the 36 views from its first viewpoint, for the feature tests.
std::pair<House, std::vector<ViewImage>> unit_panorama() {
  Rng rng(3);
  House house = generate_house(HouseConfig{}, "unit", rng);
  HouseScene scene(house);
  Rng nav_rng(4);
  NavGraph g = build_nav_graph(scene, NavConfig{}, nav_rng);
  return {house, scene.render_panorama(g.viewpoints[0].position, CameraConfig{})};
}

// r2r_styled's appearance: each house has its own lighting (the same for every draw of that
// house, another for another house, none in r2r), and the spatial grid keeps where colour and
// depth are in a view, so two views with the same pooled content can still differ.
TEST(WorldFeatures, HouseLightingAndSpatialGrid) {
  const FeatureConfig plain = preset_config("r2r", 1).features;
  const FeatureConfig styled = preset_config("r2r_styled", 1).features;
  EXPECT_EQ(house_light(plain, "scanA"), (std::array<double, 3>{1.0, 1.0, 1.0}));
  EXPECT_EQ(appearance_descriptor_size(plain), 0);
  EXPECT_EQ(appearance_descriptor_size(styled), 48);
  const auto light_a = house_light(styled, "scanA");
  EXPECT_EQ(house_light(styled, "scanA"), light_a);
  EXPECT_NE(house_light(styled, "scanB"), light_a);
  for (double gain : light_a) {
    EXPECT_GT(gain, 0.2);
    EXPECT_LT(gain, 5.0);
  }
  const auto [house, views] = unit_panorama();
  Rng noise_a(1), noise_b(1), noise_c(1);
  const auto f_plain = FeatureExtractor(plain).extract(views, house, noise_a);
  const auto f_styled = FeatureExtractor(styled).extract(views, house, noise_b);
  ASSERT_EQ(f_plain.size(), f_styled.size());  // the same dimension
  EXPECT_NE(f_plain, f_styled);
  // Another house's lighting on the same views changes the features.
  House relit = house;
  relit.scan_id = "other";
  EXPECT_NE(FeatureExtractor(styled).extract(views, relit, noise_c), f_styled);
}

// r2r_variants: every object of every house has a look of its own, the same on every call.
TEST(WorldFeatures, ObjectVariants) {
  const FeatureConfig variants = preset_config("r2r_variants", 1).features;
  EXPECT_EQ(variants.object_variant_dims, 32);
  EXPECT_EQ(appearance_descriptor_size(variants), 48 + 32);
  EXPECT_EQ(object_variant("scanA", 3, 32), object_variant("scanA", 3, 32));
  EXPECT_NE(object_variant("scanA", 3, 32), object_variant("scanA", 4, 32));
  EXPECT_NE(object_variant("scanA", 3, 32), object_variant("scanB", 3, 32));
  double sum = 0, squares = 0;
  for (int object = 0; object < 50; ++object)
    for (float x : object_variant("scanA", object, 32)) {
      sum += x;
      squares += x * x;
    }
  EXPECT_NEAR(sum / 1600, 0.0, 0.1);  // N(0, 1)
  EXPECT_NEAR(squares / 1600, 1.0, 0.15);
  const auto [house, views] = unit_panorama();
  Rng noise_a(1), noise_b(1);
  EXPECT_NE(
      FeatureExtractor(variants).extract(views, house, noise_a),
      FeatureExtractor(preset_config("r2r_styled", 1).features).extract(views, house, noise_b));
}

TEST(WorldRender, HeadingConventionZeroFacesPlusY) {
  Rng rng(11);
  HouseConfig hc;
  House house = generate_house(hc, "unit", rng);
  HouseScene scene(house);
  NavConfig nc;
  Rng nav_rng(12);
  NavGraph g = build_nav_graph(scene, nc, nav_rng);
  const auto& eye = g.viewpoints[0].position;
  CameraConfig cam;
  cam.width = 33;  // odd: the centre pixel looks exactly forward
  cam.height = 25;
  for (int step : {0, 3, 7}) {
    double h = step * geom::kViewStep;
    ViewImage v = scene.render_view(eye, h, 0.0, cam);
    RayBatch ray;
    ray.add(static_cast<float>(eye[0]), static_cast<float>(eye[1]), static_cast<float>(eye[2]),
            static_cast<float>(std::sin(h)), static_cast<float>(std::cos(h)), 0.0f);
    std::vector<RayHit> hit;
    scene.caster().intersect(ray, 1e3f, hit);
    std::size_t centre = 12 * 33 + 16;
    EXPECT_NEAR(v.depth[centre], hit[0].t, 1e-3) << "heading step " << step;
  }
}

TEST(WorldRender, DoorFramesAreSeenStraightAhead) {
  // Facing a doorway from 2 m away, the view shows the door frame, and the descriptor's
  // straight-ahead block registers it; the opening itself stays as wide as the door.
  Rng rng(31);
  HouseConfig hc;
  House house = generate_house(hc, "unit", rng);
  ASSERT_FALSE(house.doors.empty());
  HouseScene scene(house);
  CameraConfig cam;
  const int door_index = category_door();
  const std::size_t centre_door = static_cast<std::size_t>(descriptor_straight_ahead());
  int seen = 0;
  for (const Door& d : house.doors) {
    for (double side : {-1.0, 1.0}) {
      std::array<double, 3> eye{d.cx, d.cy, 1.5};
      (d.along_x ? eye[1] : eye[0]) += side * 2.0;
      // MatterSim heading: 0 faces +y, turning right (towards +x) is positive.
      double heading =
          d.along_x ? (side > 0 ? geom::kPi : 0.0) : (side > 0 ? 1.5 * geom::kPi : 0.5 * geom::kPi);
      ViewImage v = scene.render_view(eye, heading, 0.0, cam);
      std::vector<float> desc = view_descriptor(v, house);
      int door_pixels =
          static_cast<int>(std::count(v.category.begin(), v.category.end(), door_index));
      if (door_pixels == 0) continue;  // an eye inside furniture or another wall: skip
      ++seen;
      EXPECT_GT(desc[centre_door], 0.0f) << "door " << d.id;
      EXPECT_GT(desc[static_cast<std::size_t>(door_index)], 0.0f) << "door " << d.id;
    }
    // The frame does not narrow the opening: rays at knee height 7 cm inside either edge of
    // the gap (the wall ends already reach 5 cm into it, as walls close their corners) pass.
    RayBatch ray;
    const float off = static_cast<float>(d.width / 2 - 0.07);
    for (float a : {-off, off}) {
      float x = static_cast<float>(d.cx) + (d.along_x ? a : -0.5f);
      float y = static_cast<float>(d.cy) + (d.along_x ? -0.5f : a);
      ray.add(x, y, 0.5f, d.along_x ? 0.0f : 1.0f, d.along_x ? 1.0f : 0.0f, 0.0f);
    }
    std::vector<RayHit> hit;
    scene.caster().intersect(ray, 0.6f, hit);
    for (const RayHit& h : hit)
      EXPECT_EQ(h.triangle, kNoHit) << "door " << d.id << " is narrower than its width";
  }
  EXPECT_GT(seen, 0);
}

namespace {
// Whether a path visits a doorway viewpoint (one stands at the centre of every door).
bool path_has_doorway(const std::string& dir, const data::R2RPath& p) {
  const nlohmann::json scene = io::read_json(dir + "/scenes/" + p.scan + "/scene.json");
  graph::ScanGraph g =
      graph::read_connectivity(dir + "/connectivity/" + p.scan + "_connectivity.json", p.scan);
  for (const std::string& id : p.path) {
    const graph::Position& at = g.position(g.index_or_throw(id));
    for (const auto& door : scene.at("doors"))
      if (std::abs(at.x - door.at("center")[0].get<double>()) < 1e-3 &&
          std::abs(at.y - door.at("center")[1].get<double>()) < 1e-3)
        return true;
  }
  return false;
}
}  // namespace

TEST(WorldInstructions, DoorsNamedOnlyOnRoutesThroughDoorways) {
  // "door"/"doorway"/"entrance" in a wording means the path has a doorway viewpoint.
  const auto& dir = world_a();
  for (const std::string name : {"train", "val_unseen"}) {
    std::size_t with_door = 0;
    for (const data::R2RPath& p : split(dir, name)) {
      int has_doorway = -1;  // read the scene and graph only for paths whose text names a door
      for (const std::string& text : p.instructions) {
        std::string lower = text;
        std::transform(lower.begin(), lower.end(), lower.begin(), ::tolower);
        if (lower.find("door") == std::string::npos) continue;
        ++with_door;
        if (has_doorway < 0) has_doorway = path_has_doorway(dir, p) ? 1 : 0;
        EXPECT_EQ(has_doorway, 1) << p.path_id << ": '" << text << "'";
      }
    }
    EXPECT_GT(with_door, 0u) << name;
  }
}

namespace {
bool names_any(const std::string& text, const std::vector<std::string>& words) {
  return std::any_of(words.begin(), words.end(),
                     [&](const std::string& w) { return text.find(w) != std::string::npos; });
}

// One unit house with its graph, per-viewpoint sightings and sampled paths, from four seeds.
struct UnitRoutes {
  House house;
  std::unique_ptr<HouseScene> scene;
  NavGraph graph;
  std::vector<std::vector<ObjectSighting>> sightings;
  std::vector<SampledPath> paths;
};

UnitRoutes unit_routes(std::uint64_t seed, std::size_t path_count) {
  Rng rng(seed), nav_rng(seed + 1), path_rng(seed + 2);
  House house = generate_house(HouseConfig{}, "unit", rng);
  auto scene = std::make_unique<HouseScene>(house);
  NavGraph graph = build_nav_graph(*scene, NavConfig{}, nav_rng);
  std::vector<std::vector<ObjectSighting>> sightings;
  for (const Viewpoint& v : graph.viewpoints)
    sightings.push_back(
        sightings_from_panorama(scene->render_panorama(v.position, CameraConfig{})));
  std::vector<SampledPath> paths = sample_paths(graph, path_count, PathConstraints{}, path_rng);
  return UnitRoutes{std::move(house), std::move(scene), std::move(graph), std::move(sightings),
                    std::move(paths)};
}
}  // namespace

TEST(WorldInstructions, LandmarksAreVisibleFromThePath) {
  const UnitRoutes u = unit_routes(21, 30);
  const House& house = u.house;
  const HouseScene& scene = *u.scene;
  const NavGraph& g = u.graph;
  const auto& sightings = u.sightings;
  const auto& paths = u.paths;
  Rng text_rng(24);
  ASSERT_GE(paths.size(), 10u);
  // Independent semantic renders at another resolution decide visibility.
  CameraConfig check;
  check.width = 64;
  check.height = 48;
  std::size_t landmarks = 0;
  std::set<std::string> words;
  for (const SampledPath& p : paths) {
    std::set<int> visible;
    for (int node : p.nodes)
      for (const ViewImage& view :
           scene.render_panorama(g.viewpoints[static_cast<std::size_t>(node)].position, check))
        for (int id : view.object) visible.insert(id);
    for (const Instruction& ins :
         generate_instructions(house, g, sightings, p, 3, InstructionConfig{}, text_rng)) {
      for (int id : ins.landmarks) {
        EXPECT_TRUE(visible.count(id)) << "object " << id << " named in '" << ins.text << "'";
        // The text names the landmark's category (or a synonym of it).
        EXPECT_TRUE(names_any(ins.text,
                              category_words(house.objects[static_cast<std::size_t>(id)].category)))
            << "object " << id << " in '" << ins.text << "'";
        ++landmarks;
      }
      for (int room : ins.rooms)
        EXPECT_TRUE(
            names_any(ins.text, room_type_words(house.rooms[static_cast<std::size_t>(room)].type)))
            << "room " << room << " in '" << ins.text << "'";
      std::istringstream in(ins.text);
      std::string w;
      while (in >> w) words.insert(w);
    }
  }
  EXPECT_GT(landmarks, 10u);
  EXPECT_GT(words.size(), 60u);  // varied wording
}

TEST(WorldInstructions, EverySharpTurnIsWorded) {
  // The route's turns come from the text, not from guessing: a turn of over 55 degrees at a path
  // viewpoint is worded in every instruction (slight ones, 30-55, in most), and a heading change
  // under 30 degrees (no turn for the low-level teacher) is never called a turn.
  const UnitRoutes u = unit_routes(31, 40);
  const NavGraph& g = u.graph;
  Rng text_rng(34);
  ASSERT_GE(u.paths.size(), 10u);
  std::size_t sharp = 0, slight = 0, slight_worded = 0;
  for (const SampledPath& p : u.paths) {
    auto edge_heading = [&](std::size_t k) {  // heading of the edge from node k to k + 1
      const auto& a = g.viewpoints[static_cast<std::size_t>(p.nodes[k])].position;
      const auto& b = g.viewpoints[static_cast<std::size_t>(p.nodes[k + 1])].position;
      return geom::heading_of_direction(b[0] - a[0], b[1] - a[1]);
    };
    for (const Instruction& ins :
         generate_instructions(u.house, g, u.sightings, p, 3, InstructionConfig{}, text_rng)) {
      const std::set<int> worded(ins.turns.begin(), ins.turns.end());
      EXPECT_EQ(worded.size(), ins.turns.size()) << "a turn worded twice in '" << ins.text << "'";
      for (std::size_t k = 1; k + 1 < p.nodes.size(); ++k) {
        const double turn = std::abs(geom::wrap_to_pi(edge_heading(k) - edge_heading(k - 1)));
        const bool said = worded.count(static_cast<int>(k)) > 0;
        if (turn > geom::deg2rad(55)) {
          ++sharp;
          EXPECT_TRUE(said) << "turn of " << geom::rad2deg(turn) << " deg at " << k
                            << " missing from '" << ins.text << "'";
        } else if (turn > geom::deg2rad(30)) {
          ++slight;
          slight_worded += said;
        } else {
          EXPECT_FALSE(said) << "heading change of " << geom::rad2deg(turn)
                             << " deg called a turn in '" << ins.text << "'";
        }
      }
    }
  }
  EXPECT_GT(sharp, 10u);
  ASSERT_GT(slight, 10u);
  EXPECT_GT(static_cast<double>(slight_worded) / static_cast<double>(slight), 0.7);
}

// r2r_terse's instructions name fewer turns and use fewer words, as R2R's writers do; what they
// do name stays true (the turns named are a subset of the route's turns over 30 degrees).
TEST(WorldInstructions, TerseConfigNamesFewerTurnsInFewerWords) {
  const UnitRoutes u = unit_routes(31, 40);
  const InstructionConfig full = preset_config("r2r", 1).instructions;
  const InstructionConfig terse = preset_config("r2r_terse", 1).instructions;
  EXPECT_LT(terse.sharp_turn_named, full.sharp_turn_named);
  EXPECT_LT(terse.median_words, full.median_words);
  auto totals = [&](const InstructionConfig& config) {
    Rng text_rng(34);
    std::size_t turns = 0, words = 0, count = 0;
    for (const SampledPath& p : u.paths)
      for (const Instruction& ins :
           generate_instructions(u.house, u.graph, u.sightings, p, 3, config, text_rng)) {
        for (int k : ins.turns) {
          EXPECT_GE(k, 1);
          EXPECT_LE(k, static_cast<int>(p.nodes.size()) - 2);
        }
        turns += ins.turns.size();
        words += static_cast<std::size_t>(std::count(ins.text.begin(), ins.text.end(), ' ') + 1);
        ++count;
      }
    return std::array<double, 2>{static_cast<double>(turns) / static_cast<double>(count),
                                 static_cast<double>(words) / static_cast<double>(count)};
  };
  const auto [full_turns, full_words] = totals(full);
  const auto [terse_turns, terse_words] = totals(terse);
  EXPECT_LT(terse_turns, 0.7 * full_turns) << full_turns << " -> " << terse_turns;
  EXPECT_GT(terse_turns, 0.2 * full_turns);  // fewer, not none
  EXPECT_LT(terse_words, 0.9 * full_words) << full_words << " -> " << terse_words;
  // Only the wording differs: the same houses, graphs and paths as r2r.
  const WorldConfig a = preset_config("r2r", 7), b = preset_config("r2r_terse", 7);
  EXPECT_EQ(a.train_scans, b.train_scans);
  EXPECT_EQ(a.train_paths, b.train_paths);
  EXPECT_EQ(a.house.max_width, b.house.max_width);
  EXPECT_EQ(a.aug_paths_factor, b.aug_paths_factor);
}

TEST(WorldInstructions, StartIsWordedFromTheAgentsView) {
  // Discretized agents start facing the episode heading snapped to its 30-degree view; the first
  // clause says to turn exactly when the low-level teacher does (first edge over 30 degrees off
  // that view), and which way.
  const UnitRoutes u = unit_routes(31, 40);
  const NavGraph& g = u.graph;
  Rng text_rng(35);
  std::size_t turned = 0, straight = 0, snapping_decided = 0;
  for (const SampledPath& p : u.paths) {
    const auto& a = g.viewpoints[static_cast<std::size_t>(p.nodes[0])].position;
    const auto& b = g.viewpoints[static_cast<std::size_t>(p.nodes[1])].position;
    const double edge = geom::heading_of_direction(b[0] - a[0], b[1] - a[1]);
    const double view = geom::view_heading(geom::heading_step(geom::normalize_heading(p.heading)));
    const double off = geom::wrap_to_pi(edge - view);
    const int expected = std::abs(off) <= geom::deg2rad(30) ? 0 : (off < 0 ? -1 : 1);
    const double raw = geom::wrap_to_pi(edge - p.heading);
    snapping_decided += (std::abs(raw) <= geom::deg2rad(30)) != (expected == 0);
    for (const Instruction& ins :
         generate_instructions(u.house, g, u.sightings, p, 3, InstructionConfig{}, text_rng)) {
      EXPECT_EQ(ins.start_turn, expected) << "'" << ins.text << "'";
      (expected == 0 ? straight : turned) += 1;
      if (expected == 0 || std::abs(off) >= geom::deg2rad(140)) continue;  // "turn around"
      // The turn's direction is the first one the text names (side phrases come after it).
      std::string lower = ins.text;
      std::transform(lower.begin(), lower.end(), lower.begin(), ::tolower);
      const auto left = lower.find("left"), right = lower.find("right");
      EXPECT_EQ(expected < 0, left < right) << "'" << ins.text << "'";
    }
  }
  EXPECT_GT(turned, 10u);
  EXPECT_GT(straight, 3u);
  std::cout << "paths whose start wording the snapping decides: " << snapping_decided << " of "
            << u.paths.size() << "\n";
}

TEST(WorldErrors, BadPresetAndUnwritableDirectory) {
  EXPECT_THROW(preset_config("huge", 1), DataError);
  try {
    preset_config("huge", 1);
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("huge"), std::string::npos);
  }
  std::string blocker = temp_root() + "/a_file";
  io::write_file_atomic(blocker, "x");
  EXPECT_THROW(build_world(quiet_tiny(1), blocker + "/out"), DataError);
}

#ifdef VLN_WORLD_TOOL
namespace {
int run_tool(const std::string& args) {
  std::string cmd =
      std::string(VLN_WORLD_TOOL) + " " + args + " >/dev/null 2>" + temp_root() + "/stderr.txt";
  int status = std::system(cmd.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}
}  // namespace

TEST(WorldTool, BadArgumentsExitWithCode2AndAMessage) {
  EXPECT_EQ(run_tool("build --preset huge --out " + temp_root() + "/x"), 2);
  EXPECT_NE(io::read_file(temp_root() + "/stderr.txt").find("preset"), std::string::npos);
  EXPECT_EQ(run_tool("build --preset tiny"), 2);  // --out missing
  EXPECT_EQ(run_tool("build --preset tiny --seed abc --out " + temp_root() + "/x"), 2);
  EXPECT_EQ(run_tool("frobnicate"), 2);
  std::string blocker = temp_root() + "/tool_file";
  io::write_file_atomic(blocker, "x");
  EXPECT_EQ(run_tool("build --preset tiny --no-progress --out " + blocker + "/out"), 2);
  EXPECT_NE(io::read_file(temp_root() + "/stderr.txt").find(blocker), std::string::npos);
  EXPECT_EQ(run_tool("stats " + temp_root() + "/does_not_exist"), 2);
  EXPECT_EQ(run_tool("stats " + world_a()), 0);
}
#endif
