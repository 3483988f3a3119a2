// Speaker-Follower through the generic trainer on the tiny world: a speaker run is validated
// and selected by BLEU and writes its instructions; vln_augment's library writes one instruction
// per augmentation path with provenance, deterministically; a follower pre-trains on train +
// augmentation, then fine-tunes on train, resuming exactly; pragmatic inference rescores the
// follower's candidates with the speaker and never chooses lambda on the reported split.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "../common/tiny_world.hpp"
#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/data/dataset.hpp"
#include "vln/data/generated_instructions.hpp"
#include "vln/decode/decode.hpp"
#include "vln/decode/pragmatic.hpp"
#include "vln/decode/speaker_run.hpp"
#include "vln/eval/bleu.hpp"
#include "vln/train/selection.hpp"
#include "vln/train/trainer.hpp"
#include "vln/world/builder.hpp"

namespace fs = std::filesystem;
using namespace vln;
using nlohmann::json;

namespace {

std::vector<json> read_log(const std::string& dir) {
  std::vector<json> lines;
  std::ifstream in(dir + "/log.jsonl");
  std::string line;
  while (std::getline(in, line)) lines.push_back(json::parse(line));
  return lines;
}

class SpeakerFollowerTraining : public ::testing::Test {
 protected:
  static std::string temp(const std::string& name) {
    auto dir = fs::temp_directory_path() / ("vln_sf_" + name + "_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    return dir.string();
  }

  static recipe::Recipe recipe(const std::string& kind, std::vector<std::string> extra = {}) {
    std::vector<std::string> sets = {"data.dir=\"" + vln::test::tiny_world() + "\"",
                                     "data.features=synthetic",
                                     "agent.kind=" + kind,
                                     "model.word_embedding=16",
                                     "model.hidden=32",
                                     "train.batch_size=8",
                                     "train.iters=8",
                                     "train.val_interval=4",
                                     "train.lr=0.005",
                                     "train.max_episode_len=10",
                                     "tokenizer.min_count=1"};
    sets.insert(sets.end(), extra.begin(), extra.end());
    return recipe::parse_recipe(json::object(), "test recipe", sets);
  }

  static train::TrainSummary train_into(const recipe::Recipe& r, const std::string& dir,
                                        std::int64_t stop_after = -1, bool resume = false) {
    train::TrainOptions options;
    options.run_dir = dir;
    options.progress = false;
    options.stop_after = stop_after;
    options.resume = resume;
    return train::train_run(r, options);
  }

  // A speaker trained once for the suite (the later tests decode with it).
  static const std::string& speaker_run() {
    static const std::string dir = [] {
      auto d = temp("speaker");
      train_into(recipe("speaker", {"train.iters=24", "train.val_interval=12"}), d);
      return d;
    }();
    return dir;
  }
};

TEST_F(SpeakerFollowerTraining, SpeakerIsValidatedAndSelectedByBleu) {
  const auto& dir = speaker_run();
  int validations = 0;
  for (const auto& line : read_log(dir)) {
    if (line["type"] == "val") {
      ++validations;
      EXPECT_TRUE(line.contains("bleu")) << line.dump();
      EXPECT_FALSE(line.contains("sr")) << line.dump();
      EXPECT_GE(line["bleu"].get<double>(), 0.0);
      EXPECT_LE(line["bleu"].get<double>(), line["unpenalized_bleu"].get<double>() + 1e-9);
    }
    if (line["type"] == "selection") {
      EXPECT_EQ(line["rule"], train::kSpeakerSelectionRule);
      EXPECT_TRUE(line["selected"].contains("bleu"));
    }
  }
  EXPECT_EQ(validations, 4);  // val_seen and val_unseen at 12 and 24
  EXPECT_TRUE(fs::exists(dir + "/checkpoints/best_val_unseen.pt"));
  EXPECT_TRUE(fs::exists(dir + "/curves.png"));
}

TEST_F(SpeakerFollowerTraining, SpeakerRunWritesItsInstructionsAndTheirBleu) {
  const auto& dir = speaker_run();
  auto evaluated = decode::evaluate_speaker_run(dir, "val_unseen", "best", "", {}, false);
  ASSERT_TRUE(fs::exists(evaluated.instructions_path));
  ASSERT_TRUE(fs::exists(evaluated.r2r_path));
  // The written file scores the same as the run said (what vln_eval --instructions reads).
  data::Dataset dataset(vln::test::tiny_world());
  const auto episodes = dataset.load_episodes("val_unseen");
  const auto again = eval::score_instructions(
      episodes, data::read_generated_instructions(evaluated.instructions_path), "file",
      dataset.split_path("val_unseen"));
  EXPECT_DOUBLE_EQ(100 * again.bleu.bleu, evaluated.bleu);
  EXPECT_EQ(static_cast<std::int64_t>(again.paths_scored), evaluated.paths_scored);
  EXPECT_GT(evaluated.paths_scored, 0);
  // The readable copy has one instruction per path of the split.
  EXPECT_EQ(data::read_r2r(evaluated.r2r_path).size(),
            data::read_r2r(dataset.split_path("val_unseen")).size());
}

TEST_F(SpeakerFollowerTraining, AugmentationIsOneInstructionPerPathWithProvenanceAndDeterministic) {
  const auto& dir = speaker_run();
  const std::string paths = vln::test::tiny_world() + "/" + world::kAugPathsFile;
  const auto out = temp("aug") + ".json";
  auto summary = decode::augment_with_speaker(dir, paths, out, "best", {}, false, false);
  const auto written = data::read_r2r(out);
  const auto source = data::read_r2r(paths);
  ASSERT_EQ(written.size(), source.size());
  EXPECT_EQ(summary.paths, static_cast<std::int64_t>(source.size()));
  for (std::size_t i = 0; i < written.size(); ++i) {
    EXPECT_EQ(written[i].path, source[i].path);
    EXPECT_EQ(written[i].instructions.size(), 1u);
  }
  const auto provenance = io::read_json(summary.provenance_path);
  EXPECT_EQ(provenance["speaker_run"], dir);
  EXPECT_EQ(provenance["paths"], summary.paths);
  // Never overwritten silently; the same speaker writes the same bytes again.
  EXPECT_THROW(decode::augment_with_speaker(dir, paths, out, "best", {}, false, false), DataError);
  const auto first = io::read_file(out);
  decode::augment_with_speaker(dir, paths, out, "best", {}, true, false);
  EXPECT_EQ(io::read_file(out), first);
  fs::remove(out);
  fs::remove(summary.provenance_path);
}

TEST_F(SpeakerFollowerTraining, PretrainingOnAugmentationThenFineTuningResumesExactly) {
  const auto aug = temp("aug_for_follower") + ".json";
  decode::augment_with_speaker(speaker_run(), vln::test::tiny_world() + "/" + world::kAugPathsFile,
                               aug, "best", {}, false, false);
  const auto r =
      recipe("follower", {"data.augmentation=\"" + aug + "\"", "train.pretrain_iters=5"});
  const auto straight = temp("pretrain_straight"), resumed = temp("pretrain_resumed");
  train_into(r, straight);
  auto log = read_log(straight);
  std::vector<std::string> phases;
  for (const auto& line : log)
    if (line["type"] == "train") phases.push_back(line["phase"]);
  ASSERT_EQ(phases.size(), 8u);
  EXPECT_EQ(phases[4], "pretrain");
  EXPECT_EQ(phases[5], "finetune");
  const auto run = io::read_json(straight + "/run.json");
  ASSERT_TRUE(run.contains("augmentation"));
  EXPECT_EQ(run["augmentation"]["pretrain_iters"], 5);
  EXPECT_TRUE(run["augmentation"].contains("provenance"));  // the speaker run behind it
  // Interrupted inside pre-training, resumed: every loss as in the uninterrupted run.
  train_into(r, resumed, 3);
  train_into(r, resumed, -1, /*resume=*/true);
  std::vector<double> a, b;
  for (const auto& line : log)
    if (line["type"] == "train") a.push_back(line["loss_total"]);
  for (const auto& line : read_log(resumed))
    if (line["type"] == "train") b.push_back(line["loss_total"]);
  EXPECT_EQ(a, b);
  // Pre-training without an augmentation file is refused naming the key.
  try {
    recipe("follower", {"train.pretrain_iters=5"});
    ADD_FAILURE() << "accepted pre-training without data.augmentation";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("data.augmentation"), std::string::npos) << e.what();
  }
  for (const auto& d : {straight, resumed}) fs::remove_all(d);
  fs::remove(aug);
}

TEST(PragmaticChoice, LambdaWeighsTheStandardisedScores) {
  const std::vector<double> speaker = {-10, -2, -6}, follower = {-1, -5, -2};
  EXPECT_EQ(decode::pragmatic_choice(speaker, follower, 0.0, 1, 1), 0u);  // the follower's best
  EXPECT_EQ(decode::pragmatic_choice(speaker, follower, 1.0, 1, 1), 1u);  // the speaker's best
  // 0.5: -5.5, -3.5, -4 -> 1; with the speaker's spread 4x wider its votes count a quarter.
  EXPECT_EQ(decode::pragmatic_choice(speaker, follower, 0.5, 1, 1), 1u);
  EXPECT_EQ(decode::pragmatic_choice(speaker, follower, 0.5, 4, 1), 0u);
}

TEST_F(SpeakerFollowerTraining, PragmaticDecodingRescoresTheSearchAndChoosesLambdaElsewhere) {
  const auto follower = temp("pragmatic_follower");
  train_into(recipe("follower", {"train.iters=16", "train.val_interval=16"}), follower);
  data::Dataset dataset(vln::test::tiny_world());
  const auto episodes = dataset.load_episodes("val_unseen");
  decode::PragmaticOptions options;
  options.search = {"beam", 3};
  options.speaker_run = speaker_run();
  // lambda 0 is the follower alone: the beam search's own best route.
  options.lambda = 0.0;
  auto zero =
      decode::decode_pragmatic(follower, "best", "val_unseen", episodes, options, "", "", false);
  auto beam = decode::decode_run(follower, episodes, "best", "", "", false, "", {"beam", 3});
  ASSERT_EQ(zero.results.size(), beam.results.size());
  for (std::size_t i = 0; i < beam.results.size(); ++i) {
    const auto &a = zero.results[i].trajectory, &b = beam.results[i].trajectory;
    ASSERT_EQ(a.size(), b.size()) << i;
    for (std::size_t k = 0; k < a.size(); ++k) {
      EXPECT_EQ(a[k].viewpoint, b[k].viewpoint) << i << " " << k;
      EXPECT_EQ(a[k].heading, b[k].heading) << i << " " << k;
      EXPECT_EQ(a[k].elevation, b[k].elevation) << i << " " << k;
    }
  }
  // Chosen on val_seen: the sweep is recorded and the choice is on it.
  options.lambda.reset();
  options.lambda_split = "val_seen";
  auto chosen =
      decode::decode_pragmatic(follower, "best", "val_unseen", episodes, options, "", "", false);
  ASSERT_TRUE(chosen.choice.contains("sweep"));
  EXPECT_EQ(chosen.choice["sweep"].size(), 21u);
  EXPECT_EQ(chosen.choice["lambda_split"], "val_seen");
  EXPECT_GE(chosen.lambda, 0.0);
  EXPECT_LE(chosen.lambda, 1.0);
  EXPECT_GT(chosen.choice["sigma_speaker"].get<double>(), 0.0);
  // Choosing lambda on the reported split is refused unless asked for.
  options.lambda_split = "val_unseen";
  EXPECT_THROW(
      decode::decode_pragmatic(follower, "best", "val_unseen", episodes, options, "", "", false),
      DataError);
  // A speaker run is not a follower.
  options.lambda = 0.5;
  EXPECT_THROW(decode::decode_pragmatic(speaker_run(), "best", "val_unseen", episodes, options, "",
                                        "", false),
               DataError);
  fs::remove_all(follower);
}

}  // namespace
