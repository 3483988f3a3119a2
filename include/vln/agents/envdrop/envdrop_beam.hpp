// Beam search for EnvDrop's listener (the reference's `--beam` is broken in its snapshot, digest
// 6.7): per episode, K hypotheses over the listener's candidate decisions, scored by the sum of
// log pi(a_t) (STOP included). Each step expands every live hypothesis by all its candidates,
// keeps the K best expansions (a STOP completes its hypothesis), and stops when no hypothesis
// is live or after max_steps decisions (live ones then complete as they stand). The result is
// the best completed route. With `mask_visited` (the reference's `--submit` behaviour) the
// candidates a hypothesis already visited are masked.
#pragma once

#include <vector>

#include "vln/agents/envdrop/envdrop_agent.hpp"

namespace vln::agents {

struct EnvDropBeamOptions {
  int beam_size = 1;
  bool mask_visited = false;
  int max_steps = 20;
};

struct EnvDropRoute {
  eval::AgentResult result;
  double log_prob = 0;  ///< sum of log pi of its decisions
};

/// The completed routes of each episode's search, best first (at most beam_size each), with
/// the agent's networks as they are (the caller sets eval mode); no gradient.
std::vector<std::vector<EnvDropRoute>> envdrop_beam_search(
    EnvDropAgent& agent, const Workspace& workspace,
    const std::vector<const data::Episode*>& episodes, const EnvDropBeamOptions& options);

}  // namespace vln::agents
