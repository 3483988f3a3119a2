// Reference agents of the R2R baselines (Matterport3DSimulator tasks/R2R/agent.py, eval.py),
// producing results files that the Evaluator scores.
#pragma once

#include <cstdint>
#include <vector>

#include "vln/data/episode.hpp"
#include "vln/eval/results.hpp"

namespace vln::graph {
class NavGraphSet;
}

namespace vln::eval {

/// Oracle: walks the graph shortest path start -> goal (ScanGraph::shortest_path), one entry
/// per viewpoint. The start entry keeps the episode heading; each later entry faces the
/// direction of the move that reached it (heading atan2(dx, dy) in [0, 2pi), elevation 0).
/// Episodes without a goal (one-viewpoint paths) stay at the start.
std::vector<AgentResult> shortest_agent(const std::vector<data::Episode>& episodes,
                                        const graph::NavGraphSet& graphs);

/// Stays at the start: trajectory = [[start, heading, 0]].
std::vector<AgentResult> stop_agent(const std::vector<data::Episode>& episodes);

/// MatterSim's RandomAgent, run through vln::sim::Simulator (R2R settings, discretized): draw
/// s uniformly from {-11, ..., 0}; then for at most 30 steps: if s >= 5 stop; else if s < 0 turn
/// right 30 degrees (s += 1, choosing a random initial direction); else if a navigable location
/// other than the current one is in view, go forward to navigableLocations[1] (s += 1); else
/// turn right. Every state after an action is appended (turns too), the stop is not - as the
/// original. The original draws s for a batch with random.sample (distinct values within a
/// batch); here each episode draws its own s from an Rng seeded by (seed, instr_id), so results
/// do not depend on batching or episode order and are deterministic per seed.
std::vector<AgentResult> random_agent(const std::vector<data::Episode>& episodes,
                                      const graph::NavGraphSet& graphs, std::uint64_t seed);

/// The low-level shortest-path teacher of the Seq2Seq baseline (vln::sim::teacher_action) acted
/// out as Seq2Seq acts: `forward` goes to navigableLocations[1], which is not always the next
/// hop, so the teacher may leave the annotated path and replan. At most `max_steps` actions
/// (the Seq2Seq episode budget, reference 20); every state after an action is recorded, as the
/// Seq2Seq agent records them. Its scores are the ceiling of a perfect imitator of that
/// teacher under the same budget. max_steps < 0 -> vln::DataError (field "max_steps").
std::vector<AgentResult> teacher_agent(const std::vector<data::Episode>& episodes,
                                       const graph::NavGraphSet& graphs, int max_steps = 20);

/// EnvDrop's candidate teacher (the next viewpoint on the shortest path, STOP at the goal) acted
/// out through vln::sim::PanoramicEnv: every move is EnvDrop's make_equiv_action (up/down to
/// the candidate's row, right turns to its view, then the move), and the trajectory is the
/// executor's, one entry per low-level action after the start, as EnvDrop records it. At most
/// `max_steps` panoramic decisions (the STOP included, as EnvDrop's maxAction loop); SR 1 by
/// construction whenever the budget covers the shortest path. max_steps < 0 -> DataError.
std::vector<AgentResult> panoramic_teacher_agent(const std::vector<data::Episode>& episodes,
                                                 const graph::NavGraphSet& graphs,
                                                 int max_steps = 20);

}  // namespace vln::eval
