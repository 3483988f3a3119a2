// eval/statistics: the numbers vln_compare prints, against values computed by hand.
#include <gtest/gtest.h>

#include <cmath>

#include "vln/core/error.hpp"
#include "vln/eval/statistics.hpp"

using namespace vln::eval;

TEST(Statistics, MeanSampleSdAndTheTIntervalOfTheMean) {
  const std::vector<double> v = {1, 2, 3, 4};
  EXPECT_DOUBLE_EQ(mean(v), 2.5);
  EXPECT_NEAR(sample_sd(v), std::sqrt(5.0 / 3.0), 1e-12);  // sum of squares 5, n - 1 = 3
  // t(0.975, 3 dof) = 3.182446305; half-width = t * sd / sqrt(4).
  const auto ci = t_interval(v);
  const double half = 3.182446305284263 * std::sqrt(5.0 / 3.0) / 2;
  EXPECT_NEAR(ci.low, 2.5 - half, 1e-9);
  EXPECT_NEAR(ci.high, 2.5 + half, 1e-9);
  // 90 %: t(0.95, 3) = 2.353363435.
  EXPECT_NEAR(t_interval(v, 0.90).high, 2.5 + 2.353363434801823 * std::sqrt(5.0 / 3.0) / 2, 1e-9);
  EXPECT_DOUBLE_EQ(sample_sd({7}), 0.0);
  EXPECT_THROW(t_interval({7}), vln::InternalError);
  EXPECT_THROW(mean({}), vln::InternalError);
}

TEST(Statistics, PairedDifferencesAreSecondMinusFirstInOrder) {
  EXPECT_EQ(paired_differences({0.5, 0.25}, {0.75, 0.0}), (std::vector<double>{0.25, -0.25}));
  EXPECT_THROW(paired_differences({1}, {1, 2}), vln::InternalError);
}

TEST(Statistics, CellsShowRatesInPercentAndTheChosenSpread) {
  EXPECT_EQ(format_cell({0.5, 0.6}, true, false, Spread::kStandardDeviation), "55.0 ± 7.1");
  EXPECT_EQ(format_cell({1.25}, false, false, Spread::kStandardDeviation), "1.25");
  EXPECT_EQ(format_cell({-0.05, 0.05}, true, true, Spread::kStandardDeviation), "+0.0 ± 7.1");
  // n = 2: t(0.975, 1) = 12.7062; half = 12.7062 * 0.0707107 / sqrt(2) = 0.635310.
  EXPECT_EQ(format_cell({0.5, 0.6}, true, false, Spread::kConfidenceInterval),
            "55.0 [-8.5, 118.5]");
}

TEST(Statistics, ComparisonTableHasRowsAndPairedDifferences) {
  Summary a1, a2, b1, b2;
  a1.success_rate = 0.50;
  a2.success_rate = 0.40;
  b1.success_rate = 0.60;
  b2.success_rate = 0.45;
  a1.nav_error = a2.nav_error = b1.nav_error = b2.nav_error = 3.0;
  const std::vector<ComparisonRow> rows = {{"base", 2, {{"val_unseen", {a1, a2}}}},
                                           {"+ CUM", 2, {{"val_unseen", {b1, b2}}}}};
  const std::vector<const SummaryMetric*> metrics = {&summary_metric("sr", "t"),
                                                     &summary_metric("ne", "t")};
  const auto table = comparison_table(rows, {"val_unseen"}, metrics, {{"base", "+ CUM"}},
                                      Spread::kStandardDeviation, "T");
  EXPECT_NE(table.find("### T"), std::string::npos);
  EXPECT_NE(table.find("| agent | n | val_unseen SR | val_unseen NE |"), std::string::npos);
  EXPECT_NE(table.find("| base | 2 | 45.0 ± 7.1 | 3.00 ± 0.00 |"), std::string::npos) << table;
  // differences +0.10 and +0.05: mean 7.5 points, sd 3.5
  EXPECT_NE(table.find("| + CUM − base (paired) | 2 | +7.5 ± 3.5 | +0.00 ± 0.00 |"),
            std::string::npos)
      << table;
  EXPECT_THROW(comparison_table(rows, {"val_unseen"}, metrics, {{"base", "nope"}},
                                Spread::kStandardDeviation),
               vln::DataError);
  EXPECT_THROW(summary_metric("bleu", "--metrics"), vln::DataError);
}

// One run, one house, episodes {0, 1}: a draw's mean is 0, 0.5 or 1 (1/4, 1/2, 1/4), so the 95 %
// percentile interval of 2000 draws is [0, 1] around the mean 0.5.
TEST(Statistics, BootstrapOfTwoEpisodesSpansWhatTheirDrawsCanGive) {
  const EpisodeTable table{{"h", "h"}, {{0.0, 1.0}}};
  const auto e = bootstrap_mean(table);
  EXPECT_DOUBLE_EQ(e.value, 0.5);
  EXPECT_DOUBLE_EQ(e.interval.low, 0.0);
  EXPECT_DOUBLE_EQ(e.interval.high, 1.0);
  EXPECT_EQ(e.runs, 1u);
  EXPECT_EQ(e.houses, 1u);
  EXPECT_EQ(e.episodes, 2u);
  // Constant values: the interval is the value.
  const auto flat = bootstrap_mean({{"a", "b", "c"}, {{0.25, 0.25, 0.25}, {0.25, 0.25, 0.25}}});
  EXPECT_DOUBLE_EQ(flat.interval.low, 0.25);
  EXPECT_DOUBLE_EQ(flat.interval.high, 0.25);
}

// Houses are the cluster: two houses of ten episodes, one all successes and one all failures. A
// draw of two houses gives 0, 0.5 or 1, so the interval is [0, 1]; resampling the twenty
// episodes alone would give about 0.5 +- 0.22.
TEST(Statistics, BootstrapResamplesHousesBeforeEpisodes) {
  EpisodeTable table;
  for (int e = 0; e < 20; ++e) table.houses.push_back(e < 10 ? "A" : "B");
  table.runs.push_back(std::vector<double>(20, 0.0));
  for (int e = 0; e < 10; ++e) table.runs[0][static_cast<std::size_t>(e)] = 1.0;
  const auto e = bootstrap_mean(table);
  EXPECT_DOUBLE_EQ(e.value, 0.5);
  EXPECT_EQ(e.houses, 2u);
  EXPECT_DOUBLE_EQ(e.interval.low, 0.0);
  EXPECT_DOUBLE_EQ(e.interval.high, 1.0);
}

// Runs are resampled too: two seeds whose values differ everywhere by 0.5 (one house, equal
// episodes) give draws 0.25, 0.5 and 0.75 around 0.5.
TEST(Statistics, BootstrapResamplesSeeds) {
  const EpisodeTable table{{"h", "h"}, {{0.25, 0.25}, {0.75, 0.75}}};
  const auto e = bootstrap_mean(table);
  EXPECT_DOUBLE_EQ(e.value, 0.5);
  EXPECT_DOUBLE_EQ(e.interval.low, 0.25);
  EXPECT_DOUBLE_EQ(e.interval.high, 0.75);
  // The same seed draws the same interval; another seed may differ but not the value.
  EXPECT_DOUBLE_EQ(bootstrap_mean(table).interval.low, e.interval.low);
}

// Paired differences: b = a + 0.1 on every episode of every run: exactly +0.1, interval too.
TEST(Statistics, PairedBootstrapDifferenceIsSecondMinusFirst) {
  const EpisodeTable a{{"x", "y", "y"}, {{0.0, 1.0, 0.5}, {1.0, 0.0, 0.0}}};
  EpisodeTable b = a;
  for (auto& run : b.runs)
    for (auto& v : run) v += 0.1;
  const auto d = bootstrap_paired_difference(a, b);
  EXPECT_NEAR(d.value, 0.1, 1e-12);
  EXPECT_NEAR(d.interval.low, 0.1, 1e-12);
  EXPECT_NEAR(d.interval.high, 0.1, 1e-12);
  EpisodeTable fewer = b;
  fewer.runs.pop_back();
  EXPECT_THROW(bootstrap_paired_difference(a, fewer), vln::InternalError);
}

// {1, 2, 3}: of the 8 sign patterns, only +++ and --- reach |sum| 6: p = 2/8. Five equal
// differences: 2/32, the smallest p five paired seeds can give. A zero mean: p = 1.
TEST(Statistics, SignFlipPValuesCountTheFlipsAsExtremeAsObserved) {
  EXPECT_DOUBLE_EQ(sign_flip_p_value({1, 2, 3}), 0.25);
  EXPECT_DOUBLE_EQ(sign_flip_p_value({0.1, 0.1, 0.1, 0.1, 0.1}), 2.0 / 32);
  EXPECT_DOUBLE_EQ(sign_flip_p_value({1, -1}), 1.0);
  // {3, -1}: the flips' sums are 2, -4, 4, -2: all reach |2|.
  EXPECT_DOUBLE_EQ(sign_flip_p_value({3, -1}), 1.0);
  // {3, 1}: sums 4, 2, -2, -4: two of four reach 4.
  EXPECT_DOUBLE_EQ(sign_flip_p_value({3, 1}), 0.5);
  // Beyond 20 differences, Monte Carlo flips: 25 equal positive ones are (almost) never matched.
  EXPECT_LT(sign_flip_p_value(std::vector<double>(25, 1.0), 20000), 0.001);
}
