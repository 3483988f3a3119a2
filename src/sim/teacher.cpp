#include "vln/sim/teacher.hpp"

#include <cmath>

#include "vln/core/error.hpp"

namespace vln::sim {

TeacherAction teacher_action(const graph::ScanGraph& graph, const SimState& state,
                             std::size_t goal_ix) {
  const std::size_t here = state.location.ix;
  VLN_CHECK(here < graph.size() && goal_ix < graph.size(),
            "viewpoint index out of range for scan " << graph.scan_id());
  auto make = [](LowLevelAction a) { return TeacherAction{a, action_tuple(a)}; };
  if (here == goal_ix) return make(LowLevelAction::Stop);
  const auto next = graph.next_hop(here, goal_ix);
  if (!next)
    throw DataError(graph.source().empty() ? graph.scan_id() : graph.source(),
                    "scan " + graph.scan_id(), "goal",
                    "viewpoint " + graph.id(goal_ix) + " is unreachable from " + graph.id(here));
  const double limit = geom::kPi / 6.0;
  const int row = state.viewIndex / 12;
  for (std::size_t i = 0; i < state.navigableLocations.size(); ++i) {
    const Viewpoint& loc = state.navigableLocations[i];
    if (loc.ix != *next) continue;
    if (loc.rel_heading > limit) return make(LowLevelAction::Right);
    if (loc.rel_heading < -limit) return make(LowLevelAction::Left);
    if (loc.rel_elevation > limit && row < 2) return make(LowLevelAction::Up);
    if (loc.rel_elevation < -limit && row > 0) return make(LowLevelAction::Down);
    return TeacherAction{LowLevelAction::Forward, ActionTuple{static_cast<int>(i), 0, 0}};
  }
  // Not visible: neutralise the elevation, then turn toward it.
  if (row == 0) return make(LowLevelAction::Up);
  if (row == 2) return make(LowLevelAction::Down);
  const graph::Position& target = graph.position(*next);
  const double dx = target.x - state.location.x;
  const double dy = target.y - state.location.y;
  double target_heading = geom::kPi / 2.0 - std::atan2(dy, dx);
  if (target_heading < 0) target_heading += 2.0 * geom::kPi;
  const double h = state.heading;
  if (h > target_heading && h - target_heading < geom::kPi) return make(LowLevelAction::Left);
  if (target_heading > h && target_heading - h > geom::kPi) return make(LowLevelAction::Left);
  return make(LowLevelAction::Right);
}

TeacherAction teacher_action(const graph::ScanGraph& graph, const SimState& state,
                             const std::string& goal_viewpoint_id) {
  return teacher_action(graph, state, graph.index_or_throw(goal_viewpoint_id));
}

}  // namespace vln::sim
