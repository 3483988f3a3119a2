#include "vln/eval/reference_agents.hpp"

#include <cmath>
#include <memory>

#include "vln/core/error.hpp"
#include "vln/core/rng.hpp"
#include "vln/geom/angles.hpp"
#include "vln/graph/nav_graph.hpp"
#include "vln/sim/panoramic_env.hpp"
#include "vln/sim/simulator.hpp"
#include "vln/sim/teacher.hpp"

namespace vln::eval {

namespace {
// The simulator's state (environment 0) as the next trajectory entry.
void append_state(const sim::Simulator& sim, AgentResult& result) {
  const sim::SimState& s = sim.state(0);
  result.trajectory.push_back({s.location.viewpointId, s.heading, s.elevation});
}
}  // namespace

std::vector<AgentResult> shortest_agent(const std::vector<data::Episode>& episodes,
                                        const graph::NavGraphSet& graphs) {
  std::vector<AgentResult> out;
  out.reserve(episodes.size());
  for (const auto& e : episodes) {
    const graph::ScanGraph& g = graphs.scan(e.scan);
    AgentResult r;
    r.instr_id = e.instr_id;
    r.trajectory.push_back({e.path.front(), e.heading, 0.0});
    if (e.path.size() >= 2) {
      const std::size_t start = g.index_or_throw(e.path.front());
      const std::size_t goal = g.index_or_throw(e.path.back());
      const auto path = g.shortest_path(start, goal);
      for (std::size_t k = 1; k < path.size(); ++k) {
        const auto& a = g.position(path[k - 1]);
        const auto& b = g.position(path[k]);
        const double heading = geom::heading_of_direction(b.x - a.x, b.y - a.y);
        r.trajectory.push_back({g.id(path[k]), heading, 0.0});
      }
    }
    out.push_back(std::move(r));
  }
  return out;
}

std::vector<AgentResult> stop_agent(const std::vector<data::Episode>& episodes) {
  std::vector<AgentResult> out;
  out.reserve(episodes.size());
  for (const auto& e : episodes) out.push_back({e.instr_id, {{e.path.front(), e.heading, 0.0}}});
  return out;
}

std::vector<AgentResult> random_agent(const std::vector<data::Episode>& episodes,
                                      const graph::NavGraphSet& graphs, std::uint64_t seed) {
  constexpr int kMaxActions = 30;   // RandomAgent.rollout's loop bound
  constexpr int kForwardSteps = 5;  // forward moves before stopping
  sim::Simulator sim(graphs, sim::SimConfig{}, 1);
  std::vector<AgentResult> out;
  out.reserve(episodes.size());
  for (const auto& e : episodes) {
    Rng rng(seed ^ (stable_hash(e.instr_id) * 0x9E3779B97F4A7C15ULL));
    sim.newEpisode(0, e.scan, e.path.front(), e.heading, 0.0);
    AgentResult r;
    r.instr_id = e.instr_id;
    append_state(sim, r);
    auto steps = rng.uniform_int(-11, 0);
    for (int t = 0; t < kMaxActions; ++t) {
      if (steps >= kForwardSteps) break;  // stop: the state no longer changes nor is recorded
      if (steps < 0) {
        sim.makeAction(0, 0, 1.0, 0.0);  // turn right: choosing the direction
        ++steps;
      } else if (sim.navigable(0).size() > 1) {
        sim.makeAction(0, 1, 0.0, 0.0);  // forward
        ++steps;
      } else {
        sim.makeAction(0, 0, 1.0, 0.0);  // turn right until something is ahead
      }
      append_state(sim, r);
    }
    out.push_back(std::move(r));
  }
  return out;
}

std::vector<AgentResult> teacher_agent(const std::vector<data::Episode>& episodes,
                                       const graph::NavGraphSet& graphs, int max_steps) {
  if (max_steps < 0)
    throw DataError("teacher agent", "", "max_steps",
                    "expected >= 0 actions, got " + std::to_string(max_steps));
  sim::Simulator sim(graphs, sim::SimConfig{}, 1);
  std::vector<AgentResult> out;
  out.reserve(episodes.size());
  for (const auto& e : episodes) {
    sim.newEpisode(0, e.scan, e.path.front(), e.heading, 0.0);
    const graph::ScanGraph& g = sim.graph(0);
    const std::size_t goal = g.index_or_throw(e.path.back());
    AgentResult r;
    r.instr_id = e.instr_id;
    append_state(sim, r);
    for (int t = 0; t < max_steps; ++t) {
      const auto action = sim::teacher_action(g, sim.state(0), goal).action;
      if (action == sim::LowLevelAction::Stop) break;
      const sim::ActionTuple move = sim::action_tuple(action);  // forward = index 1
      sim.makeAction(0, move.index, move.heading, move.elevation);
      append_state(sim, r);
    }
    out.push_back(std::move(r));
  }
  return out;
}

std::vector<AgentResult> panoramic_teacher_agent(const std::vector<data::Episode>& episodes,
                                                 const graph::NavGraphSet& graphs, int max_steps) {
  if (max_steps < 0)
    throw DataError("panoramic teacher agent", "", "max_steps",
                    "expected >= 0 decisions, got " + std::to_string(max_steps));
  auto navigable = std::make_shared<const sim::NavigableCache>(graphs, sim::SimConfig{});
  sim::PanoramicEnv env(std::make_shared<const sim::PanoramaCache>(navigable), nullptr, 1);
  std::vector<AgentResult> out;
  out.reserve(episodes.size());
  for (const auto& e : episodes) {
    env.reset({&e});
    for (int t = 0; t < max_steps && !env.ended(0); ++t) env.step(env.teacher_choices());
    out.push_back({e.instr_id, env.trajectory(0)});
  }
  return out;
}

}  // namespace vln::eval
