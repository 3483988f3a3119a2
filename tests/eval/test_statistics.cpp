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
