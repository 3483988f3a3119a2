#include "vln/agents/envdrop/a2c.hpp"

#include "vln/core/error.hpp"

namespace vln::agents::envdrop {

double reward(const Transition& transition) {
  if (transition.ended_before) return 0.0;
  if (transition.stopped)
    return transition.distance_after < kSuccessDistance ? kStopReward : -kStopReward;
  const double progress = transition.distance_before - transition.distance_after;
  if (progress > 0) return 1.0;
  if (progress < 0) return -1.0;
  return 0.0;  // unchanged distance (EnvDrop raises here)
}

StepRewards step_rewards(const std::vector<Transition>& batch) {
  StepRewards out;
  out.reward.reserve(batch.size());
  out.mask.reserve(batch.size());
  for (const auto& transition : batch) {
    out.reward.push_back(reward(transition));
    out.mask.push_back(transition.ended_before ? 0.0 : 1.0);
  }
  return out;
}

std::vector<std::vector<double>> discounted_returns(const std::vector<std::vector<double>>& rewards,
                                                    const std::vector<double>& bootstrap,
                                                    double gamma) {
  std::vector<std::vector<double>> returns(rewards.size());
  std::vector<double> running = bootstrap;
  for (std::size_t k = rewards.size(); k-- > 0;) {
    VLN_CHECK(rewards[k].size() == running.size(), "step " << k << " has " << rewards[k].size()
                                                           << " rewards for " << running.size()
                                                           << " agents");
    for (std::size_t b = 0; b < running.size(); ++b)
      running[b] = rewards[k][b] + gamma * running[b];
    returns[k] = running;
  }
  return returns;
}

std::vector<std::vector<double>> advantages(const std::vector<std::vector<double>>& returns,
                                            const std::vector<std::vector<double>>& values) {
  VLN_CHECK(returns.size() == values.size(),
            returns.size() << " steps of returns, " << values.size() << " of values");
  std::vector<std::vector<double>> out(returns.size());
  for (std::size_t t = 0; t < returns.size(); ++t) {
    VLN_CHECK(returns[t].size() == values[t].size(), "step " << t << " sizes differ");
    out[t].resize(returns[t].size());
    for (std::size_t b = 0; b < returns[t].size(); ++b) out[t][b] = returns[t][b] - values[t][b];
  }
  return out;
}

}  // namespace vln::agents::envdrop
