#include "vln/agents/capabilities.hpp"

namespace vln::agents {

std::vector<data::TrajectoryPoint> RouteCandidate::physical_trajectory() const {
  std::vector<data::TrajectoryPoint> walk;
  if (explored) walk = *explored;
  walk.insert(walk.end(), physical_ending.begin(), physical_ending.end());
  return walk;
}

}  // namespace vln::agents
