// EnvDrop's RL arithmetic (agents/envdrop/a2c.hpp) on hand-made transitions: the reward, the
// discounted returns with the critic's bootstrap, the advantages.
#include <gtest/gtest.h>

#include <vector>

#include "vln/agents/envdrop/a2c.hpp"
#include "vln/core/error.hpp"

using namespace vln::agents::envdrop;

namespace {

Transition move(double before, double after) {
  Transition t;
  t.distance_before = before;
  t.distance_after = after;
  return t;
}

Transition stop_at(double distance) {
  Transition t = move(distance, distance);
  t.stopped = true;
  return t;
}

}  // namespace

TEST(EnvDropReward, StopEarnsPlusTwoWithinThreeMetresElseMinusTwo) {
  EXPECT_EQ(reward(stop_at(0.0)), 2.0);
  EXPECT_EQ(reward(stop_at(2.999)), 2.0);
  EXPECT_EQ(reward(stop_at(3.0)), -2.0);  // EnvDrop: dist < 3
  EXPECT_EQ(reward(stop_at(7.5)), -2.0);
}

TEST(EnvDropReward, MoveEarnsTheSignOfProgressAndZeroWhenTheDistanceIsUnchanged) {
  EXPECT_EQ(reward(move(5.0, 3.2)), 1.0);
  EXPECT_EQ(reward(move(5.0, 4.999)), 1.0);  // a sign, not the metres
  EXPECT_EQ(reward(move(3.2, 5.0)), -1.0);
  EXPECT_EQ(reward(move(4.0, 4.0)), 0.0);  // sideways: EnvDrop raises, here 0
}

TEST(EnvDropReward, EndedEpisodesGetZeroRewardAndZeroMask) {
  Transition ended = stop_at(0.0);
  ended.ended_before = true;
  const auto step = step_rewards({move(6, 4), ended, stop_at(10), move(2, 2)});
  EXPECT_EQ(step.reward, (std::vector<double>{1, 0, -2, 0}));
  EXPECT_EQ(step.mask, (std::vector<double>{1, 0, 1, 1}));
}

// Two agents, three steps. Agent 0 moves closer twice and stops at the goal (+1 +1 +2); agent 1
// moves away, sideways, closer and is still running: bootstrapped from V = 0.5.
//   agent 0: R2 = 2 + 0.9 * 0 = 2, R1 = 1 + 0.9 * 2 = 2.8, R0 = 1 + 0.9 * 2.8 = 3.52
//   agent 1: R2 = 1 + 0.9 * 0.5 = 1.45, R1 = 0 + 0.9 * 1.45 = 1.305, R0 = -1 + 0.9 * 1.305
//            = 0.1745
TEST(EnvDropReturns, DiscountBackwardsFromTheCriticsBootstrap) {
  const std::vector<std::vector<double>> rewards = {{1, -1}, {1, 0}, {2, 1}};
  const auto returns = discounted_returns(rewards, {0.0, 0.5}, 0.9);
  ASSERT_EQ(returns.size(), 3u);
  const std::vector<std::vector<double>> expected = {{3.52, 0.1745}, {2.8, 1.305}, {2.0, 1.45}};
  for (std::size_t t = 0; t < 3; ++t)
    for (std::size_t b = 0; b < 2; ++b) EXPECT_NEAR(returns[t][b], expected[t][b], 1e-12);
  // An episode that ended keeps 0 after its end (reward 0, no bootstrap) and its earlier returns
  // see only its own rewards.
  const auto ended = discounted_returns({{-1}, {2}, {0}, {0}}, {0.0}, kGamma);
  EXPECT_NEAR(ended[0][0], -1 + 0.9 * 2, 1e-12);
  EXPECT_EQ(ended[2][0], 0.0);
  EXPECT_EQ(ended[3][0], 0.0);
  EXPECT_TRUE(discounted_returns({}, {0.3}).empty());
  EXPECT_THROW(discounted_returns({{1, 2}}, {0.0}), vln::InternalError);
}

TEST(EnvDropReturns, AdvantagesAreReturnsMinusValues) {
  const auto a = advantages({{3.52, 0.1745}, {2.8, 1.305}}, {{1.0, 0.5}, {3.0, -0.2}});
  ASSERT_EQ(a.size(), 2u);
  EXPECT_NEAR(a[0][0], 2.52, 1e-12);
  EXPECT_NEAR(a[0][1], -0.3255, 1e-12);
  EXPECT_NEAR(a[1][0], -0.2, 1e-12);
  EXPECT_NEAR(a[1][1], 1.505, 1e-12);
  EXPECT_THROW(advantages({{1.0}}, {}), vln::InternalError);
}
