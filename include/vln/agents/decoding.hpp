// Decoding through the agent interface in batches: routes (any agent's decode()) or a speaker's
// instructions (describe()), what validation and the decoders of runs share.
#pragma once

#include <cstddef>
#include <vector>

#include "vln/agents/agent.hpp"
#include "vln/core/progress.hpp"
#include "vln/data/episode.hpp"
#include "vln/data/generated_instructions.hpp"
#include "vln/eval/results.hpp"

namespace vln::agents {

/// Decode `episodes` in batches of `batch_size` with `agent` (`options`: greedy by default, or
/// the agent's beam / state-factored search), ticking `bar` if given.
std::vector<eval::AgentResult> decode_episodes(Agent& agent,
                                               const std::vector<data::Episode>& episodes,
                                               std::size_t batch_size, ProgressBar* bar,
                                               const DecodeOptions& options = {});

/// The speaker's instruction for each of `episodes` (in order), decoded in batches of
/// `batch_size` with `options`, ticking `bar` if given.
data::GeneratedInstructions describe_episodes(Agent& speaker,
                                              const std::vector<data::Episode>& episodes,
                                              std::size_t batch_size, const DecodeOptions& options,
                                              ProgressBar* bar);

/// The first episode of each path (the speaker describes a route once), in file order.
std::vector<data::Episode> one_episode_per_path(const std::vector<data::Episode>& episodes);

}  // namespace vln::agents
