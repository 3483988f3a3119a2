// What an R2R agent did in one episode, and the task's success radius: the shared vocabulary of
// the evaluator (eval, which scores trajectories) and the pictures (viz, which draws them), kept
// here below both so neither depends on the other.
#pragma once

#include <string>

namespace vln::data {

/// One entry of a trajectory (results files: [viewpoint_id, heading_rad, elevation_rad]).
struct TrajectoryPoint {
  std::string viewpoint;
  double heading = 0;    ///< radians, MatterSim convention (0 = +y, right positive)
  double elevation = 0;  ///< radians, up positive
};

/// R2R's success radius: an episode succeeds when its final viewpoint lies closer than this
/// (strictly) to the goal along the navigation graph.
constexpr double kSuccessDistance = 3.0;  ///< metres

}  // namespace vln::data
