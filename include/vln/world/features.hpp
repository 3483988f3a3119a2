// Per-view feature vectors for the synthetic world, standing in for CNN (ResNet pool5)
// features: a raw descriptor of what a view shows (object categories, object colours, room
// types, depth/openness, mean colour) pooled over the whole view, plus what is straight ahead
// (door frame, floor, depth in the middle third), mixed by a fixed random projection + ReLU.
// Noise is off by default: like a CNN's, the features are a deterministic function of the
// image (measured: 15 % / 0.05 noise made no difference to the agents). Blocks are documented
// in docs/synthetic_world.md.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "vln/core/rng.hpp"
#include "vln/world/render.hpp"

namespace vln::world {

struct FeatureConfig {
  int dim = 128;                  ///< output dimension D (<= 512)
  double descriptor_noise = 0.0;  ///< relative (multiplicative) noise on the raw descriptor
  double output_noise = 0.0;      ///< additive Gaussian noise on the output (std)
  std::uint64_t projection_seed = 0x5EEDF00DULL;  ///< fixed "network weights"; not the world seed
  /// Appearance (issue 27; off in r2r): a house's lighting, per-channel gains exp(N(0, sd))
  /// times an exposure exp(N(0, sd)) on every colour it shows, drawn from its scan id (one
  /// distribution for every split: an unseen house is a new draw, not a harder one).
  double house_light_sd = 0.0;
  /// Spatial image statistics, as a CNN's activations keep where things are: mean colour and
  /// depth in each cell of a spatial_columns x spatial_rows grid over the view (0 = none).
  int spatial_columns = 0, spatial_rows = 0;
  /// Object model variants: each object of each house gets its own random look, a code of
  /// this many N(0, 1) values (from the scan id and object id), added to the descriptor
  /// weighted by the square root of the fraction of the view it covers (0 = none).
  int object_variant_dims = 0;
};

/// The look of object `object` of house `scan_id`: `dims` N(0, 1) values, the same every time.
std::vector<float> object_variant(const std::string& scan_id, int object, int dims);

/// Inputs the spatial grid and the object variants add to the descriptor (4 per grid cell:
/// mean R, G, B and depth; object_variant_dims).
int appearance_descriptor_size(const FeatureConfig& config);
/// The lighting of house `scan_id` under `config`: gains for R, G and B (1, 1, 1 when off).
std::array<double, 3> house_light(const FeatureConfig& config, const std::string& scan_id);

/// Raw descriptor layout (sizes): categories (category_count()), object colours (kColourCount),
/// room types (kRoomTypeCount), depth histogram (6) + mean depth (1), mean RGB (3).
int descriptor_size();
/// Index of the straight-ahead block in the descriptor: door frame, floor, mean depth.
int descriptor_straight_ahead();
/// Raw, noise-free descriptor of one view (square-rooted pixel fractions; see the docs).
std::vector<float> view_descriptor(const ViewImage& view, const House& house);

class FeatureExtractor {
 public:
  explicit FeatureExtractor(const FeatureConfig& config);
  int dim() const { return config_.dim; }
  /// 36 x dim floats (row = view index) for one panorama; `rng` supplies the noise.
  std::vector<float> extract(const std::vector<ViewImage>& views, const House& house,
                             Rng& rng) const;

 private:
  FeatureConfig config_;
  std::vector<float> weights_;  ///< dim x descriptor_size(), row-major
  std::vector<float> bias_;
};

}  // namespace vln::world
