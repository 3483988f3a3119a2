// EnvDrop's reinforcement-learning arithmetic (reference digest 6.3), torch-free so that it can
// be checked on hand-made transitions: the per-step reward, the discounted returns with a
// critic bootstrap for unfinished episodes, and the advantages.
#pragma once

#include <vector>

namespace vln::agents::envdrop {

inline constexpr double kGamma = 0.9;             ///< discount (EnvDrop gamma)
inline constexpr double kSuccessDistance = 3.0;   ///< metres: STOP within this is a success
inline constexpr double kStopReward = 2.0;        ///< +2 on success, -2 otherwise
inline constexpr double kValueCoefficient = 0.5;  ///< weight of the critic's squared error
inline constexpr double kEntropyCoefficient = 0.01;

/// One agent's decision at one step, as the reward sees it.
struct Transition {
  bool ended_before = false;   ///< the episode had already ended: reward 0, mask 0
  bool stopped = false;        ///< the decision was STOP
  double distance_before = 0;  ///< geodesic metres to the goal before the decision
  double distance_after = 0;   ///< ... after it (== before for STOP)
};

/// Rewards and masks of one step for a batch.
struct StepRewards {
  std::vector<double> reward, mask;
};

/// EnvDrop's reward: STOP earns +2 within kSuccessDistance of the goal, else -2; a move earns
/// sign(distance_before - distance_after). A move that leaves the distance unchanged (a
/// sideways step between viewpoints equally far from the goal) earns 0: EnvDrop raises an
/// exception there, and 0 is the sign's own value at 0. Ended episodes get reward 0, mask 0.
double reward(const Transition& transition);
StepRewards step_rewards(const std::vector<Transition>& batch);

/// R_t = r_t + gamma R_{t+1} backwards over rewards[t][b], starting from R_T = bootstrap[b]
/// (the critic's value of the final state for an episode still running after the last step, 0
/// for one that ended). Returns returns[t][b] with the shape of `rewards`.
std::vector<std::vector<double>> discounted_returns(const std::vector<std::vector<double>>& rewards,
                                                    const std::vector<double>& bootstrap,
                                                    double gamma = kGamma);

/// A_t = R_t - V(h_t), elementwise; the caller treats them as constants (detached).
std::vector<std::vector<double>> advantages(const std::vector<std::vector<double>>& returns,
                                            const std::vector<std::vector<double>>& values);

}  // namespace vln::agents::envdrop
