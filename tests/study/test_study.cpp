// The study module without training: plans and their errors, the cells a plan expands into,
// what each cell runs, how a cell's state is read from disk, and the report's estimates from
// decodes written here by hand.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/study/plan.hpp"
#include "vln/study/report.hpp"
#include "vln/study/runner.hpp"
#include "vln/study/study.hpp"

namespace fs = std::filesystem;
using namespace vln::study;
using nlohmann::json;

namespace {

std::string temp_dir(const std::string& name) {
  const auto dir = fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir.string();
}

const std::string kRecipes = std::string(VLN_SOURCE_DIR) + "/recipes/";

// Two listener arms, a speaker and a back-translation-like arm that needs two other runs.
json plan_doc() {
  return {{"name", "unit"},
          {"world", "data/unit_world"},
          {"seeds", {1, 2}},
          {"arms",
           {{{"name", "il"}, {"recipe", kRecipes + "envdrop_il_rl_quick.json"}},
            {{"name", "speaker"}, {"recipe", kRecipes + "envdrop_speaker_quick.json"}},
            {{"name", "bt"},
             {"recipe", kRecipes + "envdrop_bt_quick.json"},
             {"set",
              {{"back_translation.listener_run", "{run:il}"},
               {"back_translation.speaker_run", "{run:speaker}"}}}},
            {{"name", "il_cum"},
             {"recipe", kRecipes + "envdrop_il_rl_causal_quick.json"},
             {"set", {{"train.iters", 30}}}}}},
          {"decodings",
           {{{"name", "greedy"}},
            {{"name", "beam"}, {"decode", "beam"}, {"beam", 4}, {"arms", {"il", "il_cum"}}}}},
          {"comparisons", {{{"without", "il"}, {"with", "il_cum"}}}}};
}

Plan parse(const json& doc) {
  return parse_plan(doc.dump(2), "plan.json");
}

// The message of the DataError parsing `doc` throws ("" if none).
std::string refusal(const json& doc) {
  try {
    parse(doc);
  } catch (const vln::DataError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(StudyPlan, ReadsArmsSeedsDecodingsAndDefaults) {
  const Plan plan = parse(plan_doc());
  EXPECT_EQ(plan.name, "unit");
  ASSERT_EQ(plan.arms.size(), 4u);
  EXPECT_EQ(plan.arms[2].set.size(), 2u);
  EXPECT_EQ(run_references(plan.arms[2]), (std::vector<std::string>{"il", "speaker"}));
  EXPECT_EQ(plan.report_splits, (std::vector<std::string>{"val_seen", "val_unseen", "test"}));
  EXPECT_EQ(plan.checkpoints, (std::vector<std::string>{"best", "last"}));
  EXPECT_EQ(plan.threads, 1);
  EXPECT_TRUE(plan.decodes(plan.decodings[0], "speaker"));
  EXPECT_FALSE(plan.decodes(plan.decodings[1], "speaker"));
  json one = plan_doc();
  one.erase("decodings");
  EXPECT_EQ(parse(one).decodings.size(), 1u);  // greedy for every arm
}

TEST(StudyPlan, ErrorsNameTheEntryAndTheKey) {
  json doc = plan_doc();
  doc["arms"][1]["sets"] = json::object();
  EXPECT_NE(refusal(doc).find("arms[1]: field 'sets': unknown key"), std::string::npos)
      << refusal(doc);
  doc = plan_doc();
  doc["arms"][3]["name"] = "il";
  EXPECT_NE(refusal(doc).find("\"il\" names two arms"), std::string::npos) << refusal(doc);
  doc = plan_doc();
  doc["arms"][2]["set"]["back_translation.listener_run"] = "{run:nobody}";
  EXPECT_NE(refusal(doc).find("names no arm of the plan: \"nobody\""), std::string::npos);
  doc = plan_doc();
  doc["arms"][0]["set"] = {{"x", "{run:bt}"}};  // il <- bt <- il
  EXPECT_NE(refusal(doc).find("come back to it"), std::string::npos) << refusal(doc);
  doc = plan_doc();
  doc["decodings"][1] = {{"name", "prag"}, {"decode", "pragmatic"}};
  EXPECT_NE(refusal(doc).find("field 'speakers'"), std::string::npos) << refusal(doc);
  doc = plan_doc();
  doc["arms"][3]["seeds"] = {1};
  EXPECT_NE(refusal(doc).find("the same seeds in both arms"), std::string::npos) << refusal(doc);
  doc = plan_doc();
  doc["checkpoints"] = {"best", "first"};
  EXPECT_NE(refusal(doc).find("field 'checkpoints'"), std::string::npos);
  doc = plan_doc();
  doc["seeds"] = {1, 1};
  EXPECT_NE(refusal(doc).find("a seed is listed twice"), std::string::npos);
  doc = plan_doc();
  doc["arms"][0]["name"] = "a b";
  EXPECT_NE(refusal(doc).find("expected a name of letters"), std::string::npos);
  EXPECT_NE(refusal(json::array()).find("expected a JSON object"), std::string::npos);
}

TEST(StudyCells, TrainingsComeBeforeWhatNeedsThemWithTheirStages) {
  const std::string dir = "studies/unit";
  const Study study(parse(plan_doc()), dir);
  // Per seed: il, speaker, bt (needs both), il_cum; then the decodes.
  std::vector<std::string> ids;
  for (const auto& c : study.cells()) ids.push_back(c.id);
  ASSERT_GE(ids.size(), 8u);
  EXPECT_EQ(std::vector<std::string>(ids.begin(), ids.begin() + 8),
            (std::vector<std::string>{"train/il/s1", "train/speaker/s1", "train/bt/s1",
                                      "train/il_cum/s1", "train/il/s2", "train/speaker/s2",
                                      "train/bt/s2", "train/il_cum/s2"}));
  // Greedy for 4 arms x 2 seeds, beam for 2 x 2.
  EXPECT_EQ(ids.size(), 8u + 8u + 4u);
  const Cell& bt = study.cell("train/bt/s2");
  EXPECT_EQ(bt.stage, 2);
  ASSERT_EQ(bt.depends_on.size(), 2u);
  EXPECT_EQ(study.cells()[bt.depends_on[0]].id, "train/il/s2");
  EXPECT_EQ(study.cell("train/il_cum/s1").weight, 30);
  EXPECT_EQ(study.cell("decode/bt/s1/greedy").stage, 3);
  EXPECT_THROW(study.cell("train/il/s3"), vln::DataError);
  // The overrides: the arm's own ({run:...} resolved), then world, seed and threads.
  const auto sets = study.overrides(study.plan().arm("bt"), 2);
  EXPECT_EQ(sets, (std::vector<std::string>{
                      "back_translation.listener_run=\"studies/unit/runs/il/s2\"",
                      "back_translation.speaker_run=\"studies/unit/runs/speaker/s2\"",
                      "data.dir=\"data/unit_world\"", "train.seed=2", "train.threads=1"}));
  EXPECT_EQ(study.recipe(study.plan().arm("bt"), 2).back_translation.listener_run,
            "studies/unit/runs/il/s2");
}

TEST(StudyCells, CommandsAreTheToolsWithTheCellsArguments) {
  const Study study(parse(plan_doc()), "studies/unit");
  const Environment env{"/opt/vln/bin", "abc", "f00"};
  const Cell& train = study.cell("train/il/s1");
  EXPECT_EQ(study.cell_command(train, env),
            (std::vector<std::string>{"/opt/vln/bin/vln_study", "cell", "studies/unit/plan.json",
                                      "--study", "studies/unit", "--cell", "train/il/s1"}));
  const auto command = study.train_command(train, env, true);
  EXPECT_EQ(command.front(), "/opt/vln/bin/vln_train");
  EXPECT_EQ(command.back(), "--resume");
  const Cell& beam = study.cell("decode/il_cum/s2/beam");
  const auto outputs = study.decode_outputs(beam);
  ASSERT_EQ(outputs.size(), 6u);  // best and last x three splits
  EXPECT_EQ(outputs[0].path, "studies/unit/runs/il_cum/s2/study/beam_best_val_seen.json");
  EXPECT_EQ(
      study.eval_command(beam, outputs[3], env),
      (std::vector<std::string>{"/opt/vln/bin/vln_eval", "--run", "studies/unit/runs/il_cum/s2",
                                "--split", "val_seen", "--json", "--log-level", "warn",
                                "--checkpoint", "last", "--decode", "beam", "--beam", "4"}));
}

TEST(StudyCells, StateIsReadFromTheRunDirectoryAndItsRecord) {
  const auto dir = temp_dir("vln_study_state");
  const Study study(parse(plan_doc()), dir);
  const Environment env{"/bin", "commit-a", "world-a"};
  const Cell& cell = study.cell("train/il_cum/s1");
  const auto run = study.run_dir(cell.arm, cell.seed);
  EXPECT_EQ(study.status(cell, env).state, CellStatus::kNew);
  fs::create_directories(run + "/checkpoints");
  EXPECT_EQ(study.status(cell, env).state, CellStatus::kRedo);  // not this study's
  vln::io::write_file_atomic(study.record_path(cell), study.expected_record(cell, env).dump());
  EXPECT_EQ(study.status(cell, env).state, CellStatus::kNew);
  vln::io::write_file_atomic(run + "/checkpoints/last.pt", "x");
  EXPECT_EQ(study.status(cell, env).state, CellStatus::kResume);
  vln::io::write_file_atomic(run + "/log.jsonl",
                             json({{"type", "selection"}, {"iter", 30}}).dump() + "\n");
  vln::io::write_file_atomic(run + "/run.json", json({{"git_revision", "commit-a"}}).dump());
  EXPECT_EQ(study.status(cell, env).state, CellStatus::kDone);
  // Another commit, world or recipe: redone, saying which.
  const auto other_commit = study.status(cell, {"/bin", "commit-b", "world-a"});
  EXPECT_EQ(other_commit.state, CellStatus::kRedo);
  EXPECT_NE(other_commit.why.find("commit"), std::string::npos);
  EXPECT_EQ(study.status(cell, {"/bin", "commit-a", "world-b"}).state, CellStatus::kRedo);
  json changed = plan_doc();
  changed["arms"][3]["set"]["train.iters"] = 31;
  const Study replanned(parse(changed), dir);
  const auto differs = replanned.status(replanned.cell("train/il_cum/s1"), env);
  EXPECT_EQ(differs.state, CellStatus::kRedo);
  EXPECT_NE(differs.why.find("/recipe/train/iters"), std::string::npos) << differs.why;
  fs::remove_all(dir);
}

TEST(StudyCells, AChangedPlanIsRefusedUnlessReplannedOpenly) {
  const auto dir = temp_dir("vln_study_replan");
  const Plan plan = parse(plan_doc());
  prepare_study(plan, dir, false);
  EXPECT_EQ(vln::io::read_file(dir + "/plan.json"), plan.text);
  prepare_study(plan, dir, false);  // the same plan again
  json changed = plan_doc();
  changed["seeds"] = {1, 2, 3};
  const Plan other = parse(changed);
  EXPECT_THROW(prepare_study(other, dir, false), vln::DataError);
  EXPECT_EQ(vln::io::read_file(dir + "/plan.json"), plan.text);  // untouched
  prepare_study(other, dir, true);
  EXPECT_EQ(vln::io::read_file(dir + "/plan.json"), other.text);
  const auto history = json::parse(vln::io::read_file(dir + "/plan_history.jsonl"));
  EXPECT_EQ(history["old"], plan.text);
  EXPECT_EQ(history["new"], other.text);
  EXPECT_TRUE(history.contains("date"));
  fs::remove_all(dir);
}

// Decodes written by hand: two seeds of two arms on four episodes in two houses.
TEST(StudyReport, EstimatesComeFromTheDecodesOfEverySeed) {
  const auto dir = temp_dir("vln_study_report");
  const Study study(parse(plan_doc()), dir);
  const auto write = [&](const std::string& arm, std::int64_t seed, std::vector<int> success) {
    json episodes = json::array();
    for (std::size_t e = 0; e < success.size(); ++e)
      episodes.push_back({{"instr_id", std::to_string(e) + "_0"},
                          {"scan", e < 2 ? "houseA" : "houseB"},
                          {"success", success[e] == 1},
                          {"oracle_success", true},
                          {"nav_error", 1.0 + e},
                          {"spl", 0.5 * success[e]},
                          {"ndtw", 0.25}});
    const auto& cell = study.cell("decode/" + arm + "/s" + std::to_string(seed) + "/greedy");
    const auto out = study.decode_outputs(cell)[1];  // best, val_unseen
    fs::create_directories(fs::path(out.path).parent_path());
    vln::io::write_file_atomic(out.path, json({{"per_episode", episodes}}).dump());
  };
  write("il", 1, {1, 0, 0, 0});
  write("il", 2, {1, 1, 0, 0});
  write("il_cum", 1, {1, 1, 0, 0});
  write("il_cum", 2, {1, 1, 1, 0});
  const auto il = load_arm_split(study, "il", 0, "best", "val_unseen");
  const auto cum = load_arm_split(study, "il_cum", 0, "best", "val_unseen");
  ASSERT_EQ(il.seeds, (std::vector<std::int64_t>{1, 2}));
  EXPECT_EQ(il.houses, (std::vector<std::string>{"houseA", "houseA", "houseB", "houseB"}));
  const auto a = arm_estimate(il, "sr", {});
  EXPECT_DOUBLE_EQ(a.estimate.value, (0.25 + 0.5) / 2);
  EXPECT_EQ(a.per_seed, (std::vector<double>{0.25, 0.5}));
  EXPECT_EQ(a.estimate.houses, 2u);
  EXPECT_DOUBLE_EQ(arm_estimate(il, "ne", {}).estimate.value, 2.5);
  const auto d = difference_estimate(il, cum, "sr", {});
  EXPECT_EQ(d.per_seed, (std::vector<double>{0.25, 0.25}));
  EXPECT_DOUBLE_EQ(d.estimate.value, 0.25);
  EXPECT_DOUBLE_EQ(d.p_value, 0.5);  // two equal positive differences: 2 of 4 flips
  EXPECT_TRUE(load_arm_split(study, "bt", 0, "best", "val_unseen").seeds.empty());
  fs::remove_all(dir);
}
