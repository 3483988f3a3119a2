#include "vln/world/features.hpp"

#include <algorithm>
#include <cmath>
#include <map>

#include "vln/core/error.hpp"
#include "vln/core/hash.hpp"
#include "vln/geom/angles.hpp"

namespace vln::world {
namespace {
constexpr double kDepthEdges[] = {1.0, 2.0, 3.0, 5.0, 8.0};  // bins: <1, 1-2, 2-3, 3-5, 5-8, >8 m
constexpr int kDepthBins = 6;
constexpr int kCentreBlock = 3;  // the middle third of the columns: door frame, floor, mean depth
}  // namespace

int descriptor_size() {
  return category_count() + kColourCount + kRoomTypeCount + kDepthBins + 1 + 3 + kCentreBlock;
}

int descriptor_straight_ahead() {
  return descriptor_size() - kCentreBlock;
}

std::vector<float> view_descriptor(const ViewImage& view, const House& house) {
  std::vector<double> d(static_cast<std::size_t>(descriptor_size()), 0.0);
  const std::size_t cat0 = 0, col0 = cat0 + static_cast<std::size_t>(category_count()),
                    room0 = col0 + kColourCount, depth0 = room0 + kRoomTypeCount,
                    mean_depth = depth0 + kDepthBins, rgb0 = mean_depth + 1,
                    centre0 = static_cast<std::size_t>(descriptor_straight_ahead());
  std::size_t n = view.depth.size();
  double object_pixels = 0, centre_pixels = 0;
  const auto width = static_cast<std::size_t>(std::max(1, view.width));
  for (std::size_t k = 0; k < n; ++k) {
    const std::size_t column = k % width;
    if (3 * column >= width && 3 * column < 2 * width) {
      // What is straight ahead: where a walker would go next.
      centre_pixels += 1;
      if (view.category[k] == category_door()) d[centre0] += 1;
      if (view.category[k] == category_floor()) d[centre0 + 1] += 1;
      d[centre0 + 2] += view.depth[k] > 0 ? view.depth[k] : 10.0;
    }
    if (view.category[k] >= 0) d[cat0 + static_cast<std::size_t>(view.category[k])] += 1;
    if (view.object[k] >= 0) {
      const Object& o = house.objects[static_cast<std::size_t>(view.object[k])];
      d[col0 + static_cast<std::size_t>(o.colour)] += 1;
      object_pixels += 1;
    }
    if (view.room[k] >= 0)
      d[room0 +
        static_cast<std::size_t>(house.rooms[static_cast<std::size_t>(view.room[k])].type)] += 1;
    double z = view.depth[k] > 0 ? view.depth[k] : 10.0;
    int bin = 0;
    while (bin < kDepthBins - 1 && z >= kDepthEdges[bin]) ++bin;
    d[depth0 + static_cast<std::size_t>(bin)] += 1;
    d[mean_depth] += z;
    for (int c = 0; c < 3; ++c)
      d[rgb0 + static_cast<std::size_t>(c)] += view.rgb[3 * k + static_cast<std::size_t>(c)];
  }
  double inv = n ? 1.0 / static_cast<double>(n) : 0.0;
  std::vector<float> out(d.size());
  for (std::size_t i = 0; i < d.size(); ++i) {
    double v = d[i] * inv;
    if (i >= col0 && i < room0) v = object_pixels > 0 ? d[i] / object_pixels : 0.0;
    if (i >= centre0) {
      v = centre_pixels > 0 ? d[i] / centre_pixels : 0.0;
      v = i == centre0 + 2 ? v / 5.0 : std::sqrt(v);
    } else if (i == mean_depth)
      v = v / 5.0;
    else if (i >= rgb0)
      v = v / 255.0;
    else
      v = std::sqrt(v);  // small objects still register, as in pooled CNN activations
    out[i] = static_cast<float>(v);
  }
  return out;
}

int appearance_descriptor_size(const FeatureConfig& config) {
  return 4 * config.spatial_columns * config.spatial_rows + config.object_variant_dims;
}

std::vector<float> object_variant(const std::string& scan_id, int object, int dims) {
  Rng rng(stable_hash("object-variant/" + scan_id + "/" + std::to_string(object)));
  std::vector<float> code(static_cast<std::size_t>(dims));
  for (float& x : code) x = static_cast<float>(rng.normal(0.0, 1.0));
  return code;
}

std::array<double, 3> house_light(const FeatureConfig& config, const std::string& scan_id) {
  if (config.house_light_sd <= 0) return {1.0, 1.0, 1.0};
  Rng rng(stable_hash("house-light/" + scan_id));
  const double exposure = std::exp(rng.normal(0.0, config.house_light_sd));
  std::array<double, 3> gains{};
  for (double& g : gains) g = exposure * std::exp(rng.normal(0.0, config.house_light_sd));
  return gains;
}

namespace {

// Mean lit colour (/255) and depth (/5 m) per grid cell, row by row.
void append_spatial(const ViewImage& view, const FeatureConfig& config,
                    const std::array<double, 3>& light, std::vector<float>& out) {
  const int columns = config.spatial_columns, rows = config.spatial_rows;
  std::vector<double> sums(static_cast<std::size_t>(4 * columns * rows), 0.0);
  std::vector<double> counts(static_cast<std::size_t>(columns * rows), 0.0);
  const int width = std::max(1, view.width), height = std::max(1, view.height);
  for (std::size_t k = 0; k < view.depth.size(); ++k) {
    const int x = static_cast<int>(k % static_cast<std::size_t>(width));
    const int y = static_cast<int>(k / static_cast<std::size_t>(width));
    const auto cell = static_cast<std::size_t>((y * rows / height) * columns + x * columns / width);
    for (std::size_t c = 0; c < 3; ++c)
      sums[4 * cell + c] += std::min(255.0, light[c] * view.rgb[3 * k + c]) / 255.0;
    sums[4 * cell + 3] += (view.depth[k] > 0 ? view.depth[k] : 10.0) / 5.0;
    counts[cell] += 1;
  }
  for (std::size_t i = 0; i < sums.size(); ++i)
    out.push_back(static_cast<float>(counts[i / 4] > 0 ? sums[i] / counts[i / 4] : 0.0));
}

// The looks of the objects in view, each weighted by sqrt(its fraction of the view). `codes`
// keeps the looks drawn so far (an object is seen in several views of a panorama).
void append_object_variants(const ViewImage& view, const House& house, int dims,
                            std::map<int, std::vector<float>>& codes, std::vector<float>& out) {
  std::map<int, double> pixels;
  for (std::int32_t id : view.object)
    if (id >= 0) pixels[id] += 1;
  std::vector<double> sum(static_cast<std::size_t>(dims), 0.0);
  const double n = std::max<double>(1.0, static_cast<double>(view.object.size()));
  for (const auto& [id, count] : pixels) {
    auto [at, drawn] = codes.try_emplace(id);
    if (drawn) at->second = object_variant(house.scan_id, id, dims);
    const std::vector<float>& code = at->second;
    const double weight = std::sqrt(count / n);
    for (std::size_t i = 0; i < sum.size(); ++i) sum[i] += weight * code[i];
  }
  for (double v : sum) out.push_back(static_cast<float>(v));
}

}  // namespace

FeatureExtractor::FeatureExtractor(const FeatureConfig& config) : config_(config) {
  VLN_CHECK(config.dim > 0 && config.dim <= 512, "feature dim " << config.dim);
  VLN_CHECK(config.spatial_columns >= 0 && config.spatial_rows >= 0 &&
                (config.spatial_columns > 0) == (config.spatial_rows > 0),
            "spatial grid " << config.spatial_columns << " x " << config.spatial_rows);
  int in = descriptor_size() + appearance_descriptor_size(config);
  Rng rng(config.projection_seed);
  weights_.resize(static_cast<std::size_t>(config.dim * in));
  double scale = 2.0 / std::sqrt(static_cast<double>(in));
  for (float& w : weights_) w = static_cast<float>(rng.normal(0.0, scale));
  bias_.resize(static_cast<std::size_t>(config.dim));
  for (float& b : bias_) b = static_cast<float>(rng.normal(0.0, 0.1));
}

std::vector<float> FeatureExtractor::extract(const std::vector<ViewImage>& views,
                                             const House& house, Rng& rng) const {
  VLN_CHECK(views.size() == static_cast<std::size_t>(geom::kViewCount), "need 36 views");
  const int in = descriptor_size() + appearance_descriptor_size(config_);
  const std::array<double, 3> light = house_light(config_, house.scan_id);
  const int rgb0 = descriptor_straight_ahead() - 3;  // the mean colour block
  std::vector<float> out(static_cast<std::size_t>(geom::kViewCount * config_.dim));
  std::map<int, std::vector<float>> object_codes;
  for (int v = 0; v < geom::kViewCount; ++v) {
    const ViewImage& view = views[static_cast<std::size_t>(v)];
    std::vector<float> desc = view_descriptor(view, house);
    if (config_.house_light_sd > 0)  // the pooled colour as the house's lighting shows it
      for (int c = 0; c < 3; ++c) {
        float& mean = desc[static_cast<std::size_t>(rgb0 + c)];
        mean = static_cast<float>(std::min(1.0, light[static_cast<std::size_t>(c)] * mean));
      }
    if (config_.spatial_columns > 0) append_spatial(view, config_, light, desc);
    if (config_.object_variant_dims > 0)
      append_object_variants(view, house, config_.object_variant_dims, object_codes, desc);
    for (float& x : desc) x *= static_cast<float>(1.0 + rng.normal(0.0, config_.descriptor_noise));
    float* row = &out[static_cast<std::size_t>(v * config_.dim)];
    for (int o = 0; o < config_.dim; ++o) {
      const float* w = &weights_[static_cast<std::size_t>(o * in)];
      float acc = bias_[static_cast<std::size_t>(o)];
      for (int i = 0; i < in; ++i) acc += w[i] * desc[static_cast<std::size_t>(i)];
      acc += static_cast<float>(rng.normal(0.0, config_.output_noise));
      row[o] = acc > 0 ? acc : 0.0f;
    }
  }
  return out;
}

}  // namespace vln::world
