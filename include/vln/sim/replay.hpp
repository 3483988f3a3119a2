// Replay of scripted episodes (the engine behind `vln_sim replay`).
#pragma once

#include <nlohmann/json.hpp>
#include <string>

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

}  // namespace vln::sim
