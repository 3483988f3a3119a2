// The engines behind `vln_sim replay` (scripted episodes) and `vln_sim candidates` (EnvDrop
// candidate lists).
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "vln/sim/panorama.hpp"
#include "vln/sim/simulator.hpp"

namespace vln::sim {

/// A state in MatterSim's field names: scanId, step, viewIndex, heading, elevation,
/// location{viewpointId, ix, x, y, z, rel_heading, rel_elevation, rel_distance},
/// navigableLocations[...] (radians, metres).
nlohmann::ordered_json state_to_json(const SimState& state);

/// input: a JSON array of {"scanId", "viewpointId", "heading", "elevation",
/// "actions": [[index, heading, elevation], ...]} (radians). Returns the same entries (their
/// fields kept) plus "states": the state after newEpisode and after each action. A rejected
/// action yields the unchanged state with "error": "<message>" and the replay goes on.
/// Malformed input, unknown scans or viewpoints -> vln::DataError naming `source`,
/// "entry N" and the field.
nlohmann::ordered_json replay_episodes(std::shared_ptr<const NavigableCache> cache,
                                       const nlohmann::json& input, const std::string& source);

/// input: a JSON array of {"scanId", "viewpointId", "viewIndex" (0..35)}. Returns the same
/// entries (their fields kept) plus "candidates": EnvDrop's make_candidate list for an agent at
/// that viewpoint looking at that view, each {"viewpointId", "pointId", "idx", "heading",
/// "elevation", "normalized_heading", "distance"}: heading relative to the view (the cached
/// form, normalized_heading - (viewIndex % 12) * radians(30), not wrapped), elevation and
/// normalized_heading absolute, distance = EnvDrop's 'distance', the angular offset
/// sqrt(rel_heading^2 + rel_elevation^2) of the candidate in view pointId (radians). Malformed
/// input, unknown scans or viewpoints, excluded viewpoints -> vln::DataError naming `source`,
/// "entry N" and the field; nothing is computed before the whole input is checked.
nlohmann::ordered_json candidate_lists(const PanoramaCache& panorama, const nlohmann::json& input,
                                       const std::string& source);

}  // namespace vln::sim
