// Low-level action vocabulary shared by the simulator helpers (reference digest 1.4, 1.6, 4).
#pragma once

#include <string>

namespace vln::sim {

/// One makeAction(index, heading, elevation) call. In discretized mode only the sign of
/// heading/elevation matters (+-30 degrees); index selects navigableLocations[index].
struct ActionTuple {
  int index = 0;
  double heading = 0;
  double elevation = 0;
  bool operator==(const ActionTuple& o) const {
    return index == o.index && heading == o.heading && elevation == o.elevation;
  }
  bool operator!=(const ActionTuple& o) const { return !(*this == o); }
};

/// The six Seq2Seq outputs (MatterSim tasks/R2R/agent.py order).
enum class LowLevelAction { Left = 0, Right = 1, Up = 2, Down = 3, Forward = 4, Stop = 5 };

/// Conventional tuples: left (0,-1,0), right (0,1,0), up (0,0,1), down (0,0,-1),
/// forward (1,0,0) (= navigable index 1, the location closest to the image centre), stop (0,0,0).
ActionTuple action_tuple(LowLevelAction action);
/// "left", "right", "up", "down", "forward", "stop".
const char* action_name(LowLevelAction action);

}  // namespace vln::sim
