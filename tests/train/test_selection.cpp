// The checkpoint selection rule (include/vln/train/selection.hpp).
#include <gtest/gtest.h>

#include <cmath>

#include "vln/train/selection.hpp"

using vln::train::replaces_selected;
using vln::train::ValidationScore;

namespace {
ValidationScore score(std::int64_t iteration, double sr, double ne, std::int64_t n) {
  return {iteration, sr, ne, n};
}
}  // namespace

TEST(Selection, StandardErrorIsBinomial) {
  EXPECT_DOUBLE_EQ(vln::train::success_rate_standard_error(0.2, 400), std::sqrt(0.2 * 0.8 / 400));
  EXPECT_NEAR(vln::train::success_rate_standard_error(0.25, 2349), 0.00893, 1e-5);
  EXPECT_EQ(vln::train::success_rate_standard_error(0.5, 0), 0.0);
}

TEST(Selection, FirstValidationIsSelected) {
  EXPECT_TRUE(replaces_selected(score(500, 0.0, 9.0, 400), std::nullopt));
}

// The case: 0.205 at iteration 1000 vs 0.200 at 2000 on 400 episodes (SE 0.020) cannot be
// ranked by SR, so NE decides; a clear SR gain or loss decides by itself.
TEST(Selection, WithinOneStandardErrorTheLowerNavigationErrorWins) {
  const auto selected = score(1000, 0.205, 6.60, 400);
  EXPECT_TRUE(replaces_selected(score(2000, 0.200, 6.50, 400), selected));
  EXPECT_FALSE(replaces_selected(score(2000, 0.200, 6.70, 400), selected));
  EXPECT_FALSE(replaces_selected(score(2000, 0.215, 6.70, 400), selected));  // +1 point < SE
  EXPECT_TRUE(replaces_selected(score(2000, 0.230, 6.90, 400), selected));   // +2.5 > SE
  EXPECT_FALSE(replaces_selected(score(2000, 0.180, 5.00, 400), selected));  // -2.5 > SE
}

TEST(Selection, FullSplitNarrowsTheTieBand) {
  // +1 point: a tie on 400 episodes, a clear gain on 2,349 (SE 0.0083 at SR 0.2).
  const auto on_subset = score(1000, 0.200, 6.60, 400);
  const auto on_full = score(1000, 0.200, 6.60, 2349);
  EXPECT_FALSE(replaces_selected(score(2000, 0.210, 6.70, 400), on_subset));
  EXPECT_TRUE(replaces_selected(score(2000, 0.210, 6.70, 2349), on_full));
}

TEST(Selection, EqualScoresKeepTheEarlierCheckpoint) {
  const auto selected = score(1000, 0.25, 6.5, 2349);
  EXPECT_FALSE(replaces_selected(score(1500, 0.25, 6.5, 2349), selected));
}

TEST(Selection, ScoreRoundTripsThroughJson) {
  const auto s = score(1500, 0.25, 6.5, 2349);
  const auto back = ValidationScore::from_json(s.to_json());
  EXPECT_EQ(back.iteration, 1500);
  EXPECT_EQ(back.success_rate, 0.25);
  EXPECT_EQ(back.nav_error, 6.5);
  EXPECT_EQ(back.episodes, 2349);
}
