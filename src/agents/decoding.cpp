#include "vln/agents/decoding.hpp"

#include <algorithm>
#include <set>

namespace vln::agents {

namespace {

std::vector<const data::Episode*> pointers(const std::vector<data::Episode>& episodes,
                                           std::size_t begin, std::size_t end) {
  std::vector<const data::Episode*> out;
  for (std::size_t i = begin; i < end; ++i) out.push_back(&episodes[i]);
  return out;
}

}  // namespace

std::vector<eval::AgentResult> decode_episodes(agents::Agent& agent,
                                               const std::vector<data::Episode>& episodes,
                                               std::size_t batch_size, ProgressBar* bar,
                                               const agents::DecodeOptions& options) {
  std::vector<eval::AgentResult> results;
  results.reserve(episodes.size());
  for (std::size_t begin = 0; begin < episodes.size(); begin += batch_size) {
    std::size_t end = std::min(episodes.size(), begin + batch_size);
    auto batch = agent.decode(pointers(episodes, begin, end), options);
    for (auto& r : batch) results.push_back(std::move(r));
    if (bar) bar->tick(static_cast<std::int64_t>(end - begin));
  }
  return results;
}

data::GeneratedInstructions describe_episodes(agents::Agent& speaker,
                                              const std::vector<data::Episode>& episodes,
                                              std::size_t batch_size,
                                              const agents::DecodeOptions& options,
                                              ProgressBar* bar) {
  data::GeneratedInstructions out;
  out.reserve(episodes.size());
  for (std::size_t begin = 0; begin < episodes.size(); begin += batch_size) {
    const std::size_t end = std::min(episodes.size(), begin + batch_size);
    std::vector<const data::Episode*> batch;
    for (std::size_t i = begin; i < end; ++i) batch.push_back(&episodes[i]);
    auto words = speaker.describe(batch, options);
    for (std::size_t i = begin; i < end; ++i)
      out.push_back({episodes[i].instr_id, std::move(words[i - begin])});
    if (bar) bar->tick(static_cast<std::int64_t>(end - begin));
  }
  return out;
}

std::vector<data::Episode> one_episode_per_path(const std::vector<data::Episode>& episodes) {
  std::vector<data::Episode> out;
  std::set<std::int64_t> seen;
  for (const auto& e : episodes)
    if (seen.insert(e.path_id).second) out.push_back(e);
  return out;
}

}  // namespace vln::agents
