// Low-level shortest-path teacher of the Seq2Seq baseline (MatterSim tasks/R2R/env.py
// _shortest_path_action; reference digest section 4, "Teacher").
#pragma once

#include <string>

#include "vln/graph/nav_graph.hpp"
#include "vln/sim/actions.hpp"
#include "vln/sim/simulator.hpp"

namespace vln::sim {

struct TeacherAction {
  LowLevelAction action = LowLevelAction::Stop;
  /// The tuple the reference returns: for Forward it is (i, 0, 0) with i the index of the next
  /// hop in navigableLocations (Seq2Seq itself then executes forward as index 1, see
  /// action_tuple(LowLevelAction::Forward)); otherwise action_tuple(action).
  ActionTuple tuple;
};

/// Next action toward `goal_ix` along the graph's shortest path (next hop = graph.next_hop):
///  - at the goal: Stop;
///  - next hop in navigableLocations: Right if its rel_heading > 30 deg, Left if < -30 deg, Up
///    if rel_elevation > 30 deg and not looking up, Down if < -30 deg and not looking down,
///    else Forward (i, 0, 0);
///  - not visible: Up/Down back to the horizon first, then turn toward it: Left when the target
///    heading (pi/2 - atan2(dy, dx), into [0, 2pi), from the float64 graph positions minus the
///    state's location) is less than pi counter-clockwise, else Right.
/// Goal unreachable -> vln::DataError naming the scan and both viewpoints.
TeacherAction teacher_action(const graph::ScanGraph& graph, const SimState& state,
                             std::size_t goal_ix);
/// Same with the goal given by viewpoint id (unknown id -> DataError).
TeacherAction teacher_action(const graph::ScanGraph& graph, const SimState& state,
                             const std::string& goal_viewpoint_id);

}  // namespace vln::sim
