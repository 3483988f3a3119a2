// R2R-style instructions generated from what is actually visible along a path: the initial
// turn, rooms left and entered, landmarks passed (with the side they are on), turns at
// junctions and where to stop. Wording varies (templates, synonyms, optional details) so that
// a model has to read rather than pattern-match.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "vln/core/rng.hpp"
#include "vln/world/navigation.hpp"
#include "vln/world/render.hpp"

namespace vln::world {

/// How much of an object a viewpoint's panorama shows.
struct ObjectSighting {
  int object = -1;
  std::array<int, 12> pixels{};  ///< pixels per heading step (all three rows summed)
  float min_depth = 0;           ///< closest visible point (m)
  int total() const;
};
/// Sightings of every object visible in the 36 views, sorted by object id.
std::vector<ObjectSighting> sightings_from_panorama(const std::vector<ViewImage>& views);

struct Instruction {
  std::string text;
  std::vector<int> landmarks;  ///< ids of the objects the text names
  std::vector<int> rooms;      ///< ids of the rooms the text names
  std::vector<int> turns;      ///< positions in the path (1 .. n-2) where the text says to turn
  /// What the first clause says from the start view (the episode heading snapped to its
  /// 30-degree view): -1 turn left, +1 turn right, 0 go on (first edge within 30 degrees).
  int start_turn = 0;
};

/// The words instructions may use for an object category: its name first, then synonyms
/// ("sofa", "couch").
std::vector<std::string> category_words(int category);
/// The words instructions may use for a room type: room_type_name() first, then synonyms.
std::vector<std::string> room_type_words(RoomType type);

struct InstructionConfig {
  int min_landmark_pixels = 10;  ///< a landmark must cover this many feature pixels
  double landmark_reach = 2.2;   ///< max distance (m) from the path to a landmark passed
  double goal_reach = 2.4;       ///< max distance (m) from the goal to the stop landmark
  /// Chance that a wording names a turn of 55 degrees or more at a junction (the start's turn
  /// is always named). R2R's writers name fewer turns than a route has (issue 27's profile).
  double sharp_turn_named = 1.0;
  double slight_turn_named = 0.85;  ///< the same for turns of 30 to 55 degrees
  /// Median of the drawn word budget (log-normal, sd 0.38) that optional clauses are dropped to.
  double median_words = 32.0;
};

/// `count` differently worded instructions for `path`. `sightings[i]` belongs to viewpoint i.
std::vector<Instruction> generate_instructions(
    const House& house, const NavGraph& graph,
    const std::vector<std::vector<ObjectSighting>>& sightings, const SampledPath& path, int count,
    const InstructionConfig& config, Rng& rng);

}  // namespace vln::world
