// vln_compare end to end on the line fixture world (tests/fixtures/eval/README.md): the table's
// values, mean ± std over sources, paired differences, and what a run directory contributes.
#include <gtest/gtest.h>

#include "cli_run.hpp"

namespace {

using vln::test::run_command;
using vln::test::RunResult;
namespace fs = std::filesystem;

const std::string kCompare = VLN_COMPARE_BIN;
const std::string kEval = VLN_EVAL_BIN;
const std::string kWorld = std::string(VLN_SOURCE_DIR) + "/tests/fixtures/eval/world";
const std::string kHand = std::string(VLN_SOURCE_DIR) + "/tests/fixtures/eval/results_hand.json";

std::string table_line(const std::string& output, const std::string& start) {
  const auto at = output.find("\n" + start);
  if (at == std::string::npos) return "";
  return output.substr(at + 1, output.find('\n', at + 1) - at - 1);
}

TEST(CompareCli, TableOfHandScoredAndStopAgentResults) {
  const fs::path dir = vln::test::fresh_dir("compare_table");
  fs::copy_file(kHand, dir / "hand_val_seen.json");
  ASSERT_EQ(run_command(kEval + " --agent stop --split val_seen --data " + kWorld + " --out " +
                        (dir / "stop_val_seen.json").string())
                .code,
            0);
  const std::string hand = (dir / "hand_{split}.json").string();
  const std::string stop = (dir / "stop_{split}.json").string();
  const std::string out = (dir / "table.md").string();
  RunResult r = run_command(kCompare + " --data " + kWorld +
                            " --splits val_seen --metrics ne,osr,sr,spl,tl,ndtw --title Fixture" +
                            " --row 'Hand=" + hand + "' --row 'Twice=" + hand + "," + hand + "'" +
                            " --row 'Stop=" + stop + "' --paired 'Hand:Stop' --out " + out);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("### Fixture"), std::string::npos) << r.output;
  EXPECT_EQ(table_line(r.output, "| agent"),
            "| agent | n | val_seen NE | val_seen OSR | val_seen SR | val_seen SPL | val_seen TL | "
            "val_seen nDTW |");
  // README of the fixture: NE (2 + 0 + 8) / 3, OSR and SR 2 of 3, SPL (1 + 0.5 + 0) / 3,
  // TL (4 + 8 + 2) / 3; nDTW (e^-1/6 + e^-2/9 + e^-10/9) / 3 = 0.6588.
  EXPECT_EQ(table_line(r.output, "| Hand "),
            "| Hand | 1 | 3.33 | 66.7 | 66.7 | 50.0 | 4.67 | 65.9 |");
  EXPECT_EQ(
      table_line(r.output, "| Twice "),
      "| Twice | 2 | 3.33 ± 0.00 | 66.7 ± 0.0 | 66.7 ± 0.0 | 50.0 ± 0.0 | 4.67 ± 0.00 | 65.9 ± "
      "0.0 |");
  // The stop agent: NE = the paths' lengths (6 + 4 + 6) / 3, nothing reached, nDTW from the start.
  const std::string stop_line = table_line(r.output, "| Stop ");
  EXPECT_EQ(stop_line.rfind("| Stop | 1 | 5.33 | 0.0 | 0.0 | 0.0 | 0.00 |", 0), 0u) << stop_line;
  EXPECT_EQ(table_line(r.output, "| Stop − Hand (paired) ")
                .rfind("| Stop − Hand (paired) | 1 | +2.00 | -66.7 | -66.7 | -50.0 | -4.67 |", 0),
            0u)
      << r.output;
  EXPECT_EQ(vln::test::read_text(out), r.output);
  fs::remove_all(dir);
}

TEST(CompareCli, RunDirectoriesContributeOnlyTheirSelectedCheckpointsResults) {
  const fs::path run = vln::test::fresh_dir("compare_run");
  // Results of `last` (as vln_eval --run --checkpoint last names them) are not the run's.
  fs::copy_file(kHand, run / "results_val_seen_last.json");
  RunResult r = run_command(kCompare + " --data " + kWorld +
                            " --splits val_seen --row 'R=" + run.string() + "'");
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("results_val_seen.json: no results of the run's selected checkpoint"),
            std::string::npos)
      << r.output;
  fs::copy_file(kHand, run / "results_val_seen.json");
  r = run_command(kCompare + " --data " + kWorld +
                  " --splits val_seen --metrics sr --row 'R=" + run.string() + "'");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(table_line(r.output, "| R "), "| R | 1 | 66.7 |") << r.output;
  fs::remove_all(run);
}

TEST(CompareCli, BadArgumentsExitWithCode2) {
  const fs::path dir = vln::test::fresh_dir("compare_bad");
  fs::copy_file(kHand, dir / "hand_val_seen.json");
  const std::string base = kCompare + " --data " + kWorld + " --splits val_seen ";
  const std::string hand = " --row 'A=" + (dir / "hand_{split}.json").string() + "'";
  ASSERT_EQ(run_command(base + hand).code, 0);
  EXPECT_EQ(run_command(base + "--row nolabel").code, 2);
  RunResult r = run_command(base + hand + " --metrics speed");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("unknown metric"), std::string::npos) << r.output;
  r = run_command(base + hand + " --paired A:B");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("expected A:B naming two --row labels"), std::string::npos) << r.output;
  EXPECT_EQ(run_command(base + "--row 'A=/nonexistent/{split}.json'").code, 2);
  fs::remove_all(dir);
}

}  // namespace
