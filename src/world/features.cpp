#include "vln/world/features.hpp"

#include <cmath>

#include "vln/core/error.hpp"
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
      d[room0 + static_cast<std::size_t>(house.rooms[static_cast<std::size_t>(view.room[k])].type)] += 1;
    double z = view.depth[k] > 0 ? view.depth[k] : 10.0;
    int bin = 0;
    while (bin < kDepthBins - 1 && z >= kDepthEdges[bin]) ++bin;
    d[depth0 + static_cast<std::size_t>(bin)] += 1;
    d[mean_depth] += z;
    for (int c = 0; c < 3; ++c) d[rgb0 + static_cast<std::size_t>(c)] += view.rgb[3 * k + static_cast<std::size_t>(c)];
  }
  double inv = n ? 1.0 / static_cast<double>(n) : 0.0;
  std::vector<float> out(d.size());
  for (std::size_t i = 0; i < d.size(); ++i) {
    double v = d[i] * inv;
    if (i >= col0 && i < room0) v = object_pixels > 0 ? d[i] / object_pixels : 0.0;
    if (i >= centre0) {
      v = centre_pixels > 0 ? d[i] / centre_pixels : 0.0;
      v = i == centre0 + 2 ? v / 5.0 : std::sqrt(v);
    } else if (i == mean_depth) v = v / 5.0;
    else if (i >= rgb0) v = v / 255.0;
    else v = std::sqrt(v);  // small objects still register, as in pooled CNN activations
    out[i] = static_cast<float>(v);
  }
  return out;
}

FeatureExtractor::FeatureExtractor(const FeatureConfig& config) : config_(config) {
  VLN_CHECK(config.dim > 0 && config.dim <= 512, "feature dim " << config.dim);
  int in = descriptor_size();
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
  int in = descriptor_size();
  std::vector<float> out(static_cast<std::size_t>(geom::kViewCount * config_.dim));
  for (int v = 0; v < geom::kViewCount; ++v) {
    std::vector<float> desc = view_descriptor(views[static_cast<std::size_t>(v)], house);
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
