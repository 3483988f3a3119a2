// vln_eval --run end to end: a tiny run trained for 4 iterations by vln_train on the line
// fixture world (no vision), decoded and scored through vln_eval (which starts vln_eval_full),
// and the results files named by checkpoint.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "cli_run.hpp"

namespace {

using vln::test::read_text;
using vln::test::run_command;
using vln::test::RunResult;
namespace fs = std::filesystem;

const std::string kEval = VLN_EVAL_BIN;
const std::string kTrain = VLN_TRAIN_BIN;
const std::string kCompare = VLN_COMPARE_BIN;
const std::string kWorld = std::string(VLN_SOURCE_DIR) + "/tests/fixtures/eval/world";

// Trains on val_unseen (7 episodes), validates on both splits; once for the suite.
class TrainedRun : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = vln::test::fresh_dir("eval_run");
    const nlohmann::json recipe = {
        {"name", "eval_run_tiny"},
        {"data",
         {{"dir", kWorld},
          {"features", ""},
          {"train_split", "val_unseen"},
          {"val_splits", {"val_seen", "val_unseen"}}}},
        {"tokenizer", {{"kind", "word"}, {"min_count", 1}}},
        {"model", {{"word_embedding", 8}, {"action_embedding", 4}, {"hidden", 8}}},
        {"train", {{"batch_size", 4}, {"iters", 4}, {"val_interval", 2}, {"threads", 1}}}};
    vln::test::write_text(root_ / "recipe.json", recipe.dump(2));
    run_ = (root_ / "run").string();
    trained_ =
        run_command(kTrain + " --recipe " + (root_ / "recipe.json").string() + " --out " + run_);
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }
  void SetUp() override { ASSERT_EQ(trained_.code, 0) << trained_.output; }

  static fs::path root_;
  static std::string run_;
  static RunResult trained_;
};
fs::path TrainedRun::root_;
std::string TrainedRun::run_;
RunResult TrainedRun::trained_;

TEST_F(TrainedRun, DecodesScoresAndWritesTheResultsFile) {
  RunResult r = run_command(kEval + " --run " + run_ + " --split val_unseen");
  ASSERT_EQ(r.code, 0) << r.output;
  const std::string results = run_ + "/results_val_unseen.json";
  EXPECT_NE(r.output.find("results: " + results + "\n"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("best_val_unseen.pt (iteration "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("6 episodes (instructions <path_id>_0..2"), std::string::npos)
      << r.output;
  // One trajectory per instruction (5_3 too: it is decoded, just not scored), each from its
  // episode's start.
  const auto list = nlohmann::json::parse(read_text(results));
  ASSERT_EQ(list.size(), 7u);
  const char* ids[] = {"4_0", "4_1", "4_2", "5_0", "5_1", "5_2", "5_3"};
  for (std::size_t i = 0; i < 7; ++i) {
    EXPECT_EQ(list[i]["instr_id"], ids[i]);
    EXPECT_EQ(list[i]["trajectory"][0][0], i < 3 ? "vpA" : "vpF");
  }
  // The file scores as the run did.
  RunResult again =
      run_command(kEval + " --results " + results + " --split val_unseen --data " + kWorld);
  ASSERT_EQ(again.code, 0) << again.output;
  EXPECT_EQ(again.output.substr(again.output.find("  NE")), r.output.substr(r.output.find("  NE")));
  // The run's recipe names its dataset; --data is not needed. A missing run is an error.
  r = run_command(kEval + " --run " + root_.string() + "/nope --split val_unseen");
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("not a training run"), std::string::npos) << r.output;
}

// Decoding on another dataset than the run's own would pass its results off as the run's: it is
// refused unless --out, and the run's own results stay as they were.
TEST_F(TrainedRun, AnotherDatasetWritesOnlyToOut) {
  const std::string split = " --split val_unseen --log-level warn";
  ASSERT_EQ(run_command(kEval + " --run " + run_ + split).code, 0);
  const std::string own = read_text(run_ + "/results_val_unseen.json");
  const fs::path copy = root_ / "world_copy";
  fs::remove_all(copy);
  fs::copy(kWorld, copy, fs::copy_options::recursive);
  RunResult r = run_command(kEval + " --run " + run_ + split + " --data " + copy.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find(copy.string() + ": field '--data': is not the dataset the run"),
            std::string::npos)
      << r.output;
  const std::string out = (root_ / "copy_val_unseen.json").string();
  r = run_command(kEval + " --run " + run_ + split + " --data " + copy.string() + " --out " + out);
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(nlohmann::json::parse(read_text(out)).size(), 7u);
  EXPECT_EQ(read_text(run_ + "/results_val_unseen.json"), own);
  // The run's own dataset, spelled another way, is the run's own.
  r = run_command(kEval + " --run " + run_ + split + " --data " + kWorld + "/.");
  EXPECT_EQ(r.code, 0) << r.output;
}

TEST_F(TrainedRun, ResultsAreNamedByCheckpoint) {
  const std::string split = " --split val_seen --log-level warn";
  ASSERT_EQ(run_command(kEval + " --run " + run_ + split).code, 0);
  const std::string selected = read_text(run_ + "/results_val_seen.json");
  ASSERT_FALSE(selected.empty());
  auto written_by = [&](const std::string& checkpoint, const std::string& name) {
    fs::remove(run_ + "/" + name);
    RunResult r = run_command(kEval + " --run " + run_ + split + " --checkpoint " + checkpoint);
    EXPECT_EQ(r.code, 0) << checkpoint << ": " << r.output;
    EXPECT_TRUE(fs::exists(run_ + "/" + name)) << checkpoint << ": " << r.output;
  };
  written_by("last", "results_val_seen_last.json");
  written_by(run_ + "/checkpoints/last.pt", "results_val_seen_last.json");
  written_by(run_ + "/checkpoints/best_val_unseen.pt", "results_val_seen.json");
  fs::create_directories(run_ + "/kept");
  fs::copy_file(run_ + "/checkpoints/last.pt", run_ + "/kept/it_4.pt");
  written_by(run_ + "/kept/it_4.pt", "results_val_seen_checkpoint_it_4.json");
  written_by("last --ablate vision", "results_val_seen_last_no_vision.json");

  // Another run's checkpoint: refused unless --out, and never written into this run.
  const std::string other = (root_ / "other.pt").string();
  fs::copy_file(run_ + "/checkpoints/last.pt", other, fs::copy_options::overwrite_existing);
  RunResult r = run_command(kEval + " --run " + run_ + split + " --checkpoint " + other);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find(other + ": field '--checkpoint': is not a checkpoint of the run"),
            std::string::npos)
      << r.output;
  const std::string out = (root_ / "other_val_seen.json").string();
  r = run_command(kEval + " --run " + run_ + split + " --checkpoint " + other + " --out " + out);
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("results: " + out), std::string::npos) << r.output;
  EXPECT_EQ(nlohmann::json::parse(read_text(out)).size(), 3u);
  EXPECT_EQ(read_text(run_ + "/results_val_seen.json"), selected);
  for (const auto& entry : fs::directory_iterator(run_))
    EXPECT_EQ(entry.path().filename().string().find("other"), std::string::npos);

  // vln_compare scores the run by its selected checkpoint's file.
  r = run_command(kCompare + " --data " + kWorld +
                  " --splits val_seen --metrics sr --row 'R=" + run_ + "'");
  EXPECT_EQ(r.code, 0) << r.output;
}

// --decode: greedy is the default's file; the seq2seq agent has no search, so beam is refused
// naming --decode (exit 2) and writes nothing.
TEST_F(TrainedRun, DecodeGreedyIsTheDefaultAndSeq2SeqRefusesBeam) {
  RunResult r = run_command(kEval + " --run " + run_ + " --split val_seen --decode greedy");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("results: " + run_ + "/results_val_seen.json\n"), std::string::npos)
      << r.output;
  r = run_command(kEval + " --run " + run_ + " --split val_seen --decode beam --beam 3");
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("--decode"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("greedily only"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(run_ + "/results_val_seen_beam3.json"));
}

// Speaker-Follower through the command line: a speaker run scored by BLEU, and pragmatic
// decoding of a follower run with it (lambda chosen on the other split, the leaderboard's
// physical traversal), on the same fixture world.
class SpeakerFollowerRuns : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = vln::test::fresh_dir("eval_sf_runs");
    for (const std::string kind : {"speaker", "follower"}) {
      const nlohmann::json recipe = {
          {"name", "eval_" + kind},
          {"agent", {{"kind", kind}}},
          {"data",
           {{"dir", kWorld},
            {"features", ""},
            {"train_split", "val_unseen"},
            {"val_splits", {"val_seen", "val_unseen"}}}},
          {"tokenizer", {{"kind", "word"}, {"min_count", 1}}},
          {"model", {{"word_embedding", 8}, {"hidden", 8}}},
          {"train",
           {{"batch_size", 4}, {"iters", 4}, {"val_interval", 2}, {"max_episode_len", 6}}}};
      vln::test::write_text(root_ / (kind + ".json"), recipe.dump(2));
      const auto trained = run_command(kTrain + " --recipe " + (root_ / (kind + ".json")).string() +
                                       " --out " + (root_ / kind).string());
      ok_ = ok_ && trained.code == 0;
      log_ += trained.output;
    }
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }
  void SetUp() override { ASSERT_TRUE(ok_) << log_; }
  static std::string run(const std::string& kind) { return (root_ / kind).string(); }
  static std::string pragmatic(const std::string& extra) {
    return kEval + " --run " + run("follower") + " --split val_unseen --decode pragmatic " + extra;
  }

  static fs::path root_;
  static bool ok_;
  static std::string log_;
};
fs::path SpeakerFollowerRuns::root_;
bool SpeakerFollowerRuns::ok_ = true;
std::string SpeakerFollowerRuns::log_;

TEST_F(SpeakerFollowerRuns, SpeakerRunWritesItsInstructionsAndPrintsBleu) {
  RunResult r = run_command(kEval + " --run " + run("speaker") + " --split val_unseen --json");
  ASSERT_EQ(r.code, 0) << r.output;
  const auto json_start = r.output.find('{');
  ASSERT_NE(json_start, std::string::npos) << r.output;
  const auto score = nlohmann::json::parse(r.output.substr(json_start));
  EXPECT_GE(score["bleu"].get<double>(), 0.0);
  EXPECT_EQ(score["paths_scored"], 2);  // the fixture's two val_unseen paths
  EXPECT_TRUE(fs::exists(run("speaker") + "/instructions_val_unseen.json"));
  EXPECT_TRUE(fs::exists(run("speaker") + "/R2R_val_unseen_speaker.json"));
  r = run_command(kEval + " --run " + run("speaker") +
                  " --split val_unseen --decode state_factored");
  EXPECT_EQ(r.code, 2) << r.output;
  // Another dataset would replace the run's instructions: refused, and they stay as they were.
  const std::string written = read_text(run("speaker") + "/instructions_val_unseen.json");
  const fs::path copy = root_ / "world_copy";
  fs::remove_all(copy);
  fs::copy(kWorld, copy, fs::copy_options::recursive);
  r = run_command(kEval + " --run " + run("speaker") + " --split val_unseen --data " +
                  copy.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("is not the dataset the speaker run"), std::string::npos) << r.output;
  EXPECT_EQ(read_text(run("speaker") + "/instructions_val_unseen.json"), written);
}

TEST_F(SpeakerFollowerRuns, PragmaticDecodingChoosesLambdaOnAnotherSplitAndRecordsIt) {
  RunResult r = run_command(pragmatic("--search beam --beam 2"));
  EXPECT_EQ(r.code, 2) << r.output;  // no speaker
  EXPECT_NE(r.output.find("--speaker"), std::string::npos) << r.output;
  r = run_command(pragmatic("--speaker " + run("speaker") + " --search beam --beam 2 " +
                            "--lambda-split val_unseen"));
  EXPECT_EQ(r.code, 2) << r.output;  // lambda chosen on the reported split
  const std::string results = run("follower") + "/results_val_unseen_pragmatic_beam2.json";
  EXPECT_FALSE(fs::exists(results));
  r = run_command(pragmatic("--speaker " + run("speaker") + " --search beam --beam 2 --json"));
  ASSERT_EQ(r.code, 0) << r.output;
  ASSERT_TRUE(fs::exists(results));
  const auto choice = nlohmann::json::parse(read_text(results + ".pragmatic.json"));
  EXPECT_EQ(choice["lambda_split"], "val_seen");
  EXPECT_EQ(choice["sweep"].size(), 21u);
  EXPECT_EQ(choice["speaker_run"], run("speaker"));
  const auto chosen = nlohmann::json::parse(r.output.substr(r.output.find('{')));
  // The leaderboard's trajectory: every state the search visited, so at least as long.
  r = run_command(pragmatic("--speaker " + run("speaker") +
                            " --search beam --beam 2 --physical-traversal --json"));
  ASSERT_EQ(r.code, 0) << r.output;
  ASSERT_TRUE(fs::exists(run("follower") + "/results_val_unseen_pragmatic_beam2_physical.json"));
  const auto physical = nlohmann::json::parse(r.output.substr(r.output.find('{')));
  EXPECT_GE(physical["summary"]["lengths"].get<double>(),
            chosen["summary"]["lengths"].get<double>() - 1e-9);
}

}  // namespace
