// Trainer on the synthetic tiny world (built once into a temp dir): teacher actions, the causal
// loss inside real rollouts, a short training run that learns (and its test-time ablations),
// exact resume, checkpoint checks.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <set>

#include "../common/tiny_world.hpp"
#include "vln/agents/seq2seq/seq2seq_agent.hpp"
#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/core/rng.hpp"
#include "vln/data/dataset.hpp"
#include "vln/decode/decode.hpp"
#include "vln/eval/metrics.hpp"
#include "vln/eval/reference_agents.hpp"
#include "vln/train/batcher.hpp"
#include "vln/train/checkpoint.hpp"
#include "vln/train/run_lock.hpp"
#include "vln/train/selection.hpp"
#include "vln/train/trainer.hpp"

namespace fs = std::filesystem;
using namespace vln;
using nlohmann::json;

namespace {

class TinyWorld : public ::testing::Test {
 protected:
  static std::string run_dir(const std::string& name) {
    auto dir = fs::temp_directory_path() / ("vln_train_" + name + "_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    return dir.string();
  }

  // A small, fast recipe on the tiny world.
  static recipe::Recipe recipe(std::vector<std::string> extra = {}) {
    std::vector<std::string> sets = {"data.dir=\"" + vln::test::tiny_world() + "\"",
                                     "data.features=synthetic",
                                     "model.word_embedding=16",
                                     "model.action_embedding=8",
                                     "model.hidden=24",
                                     "train.batch_size=8",
                                     "train.iters=12",
                                     "train.val_interval=4",
                                     "train.lr=0.003",
                                     "tokenizer.min_count=1"};
    sets.insert(sets.end(), extra.begin(), extra.end());
    return recipe::parse_recipe(json::object(), "test recipe", sets);
  }
};

std::vector<json> read_log(const std::string& dir) {
  std::vector<json> lines;
  std::ifstream in(dir + "/log.jsonl");
  std::string line;
  while (std::getline(in, line)) lines.push_back(json::parse(line));
  return lines;
}

std::vector<torch::Tensor> parameters_of(const std::string& checkpoint, const recipe::Recipe& r) {
  agents::Workspace ws(
      r, fs::path(checkpoint).parent_path().parent_path().string() + "/tokenizer.txt");
  agents::Seq2SeqAgent agent(ws, torch::kCPU);
  train::load_checkpoint(checkpoint, agent.signature(), agent.modules(), {}, false);
  std::vector<torch::Tensor> out;
  for (const auto& p : agent.model()->parameters()) out.push_back(p.detach().clone());
  return out;
}

}  // namespace

TEST_F(TinyWorld, TeacherActionsReachTheGoal) {
  auto r = recipe();
  agents::Workspace ws(r);
  sim::LowLevelEnv env(ws.nav_cache, ws.features.get(), ws.train_episodes.size());
  std::vector<const data::Episode*> all;
  for (const auto& e : ws.train_episodes) all.push_back(&e);
  env.reset(all);
  std::vector<bool> stopped(all.size(), false);
  std::vector<int> steps_needed(all.size(), 0);
  for (int step = 0; step < 60; ++step) {
    std::vector<std::int64_t> actions;
    for (std::size_t i = 0; i < all.size(); ++i) {
      auto a = env.observations()[i].teacher_action;
      if (a == models::kEnd && !stopped[i]) steps_needed[i] = step + 1;  // incl. the stop
      if (a == models::kEnd) stopped[i] = true;
      actions.push_back(stopped[i] ? -1 : a);
    }
    env.step(actions);
  }
  // Where the teacher stops it is at the goal. It may also never stop: `forward` goes to
  // navigable index 1, not always the next hop, and the replanned route can loop (0.8 % of real
  // R2R val_unseen episodes within 60 steps), so most, not all, episodes end.
  std::size_t reached = 0;
  for (std::size_t i = 0; i < all.size(); ++i) {
    if (!stopped[i]) continue;
    ++reached;
    EXPECT_EQ(env.observations()[i].viewpoint, all[i]->path.back()) << all[i]->instr_id;
    EXPECT_EQ(env.observations()[i].distance_to_goal, 0.0);
  }
  EXPECT_GE(reached * 100, all.size() * 95) << reached << " of " << all.size();
  // The eval module's teacher agent acts the same teacher out through its own simulator.
  auto acted = eval::teacher_agent(ws.train_episodes, *ws.graphs, 60);
  ASSERT_EQ(acted.size(), all.size());
  for (std::size_t i = 0; i < all.size(); ++i) {
    // The start + one entry per action before the stop, or all 60 actions.
    EXPECT_EQ(acted[i].trajectory.size(),
              stopped[i] ? static_cast<std::size_t>(steps_needed[i]) : 61u)
        << all[i]->instr_id;
    EXPECT_EQ(acted[i].trajectory.back().viewpoint, env.observations()[i].viewpoint)
        << all[i]->instr_id;
  }
  int within = 0, longest = 0;
  for (int s : steps_needed) within += s <= 20, longest = std::max(longest, s);
  std::cout << "teacher episodes finished within 20 steps: " << within << "/" << all.size()
            << ", within 60: " << reached << ", longest " << longest << " steps\n";
}

TEST_F(TinyWorld, CausalLossZeroWhenDisabledPositiveAndTrainableWhenEnabled) {
  for (bool causal : {false, true}) {
    auto r = recipe({std::string("causal.enabled=") + (causal ? "true" : "false")});
    agents::Workspace ws(r);
    agents::Seq2SeqAgent agent(ws, torch::kCPU);
    sim::LowLevelEnv env(ws.nav_cache, ws.features.get(), 8);
    std::vector<const data::Episode*> batch;
    for (std::size_t i = 0; i < 8; ++i) batch.push_back(&ws.train_episodes[i]);
    torch::manual_seed(5);
    auto losses = agent.train_rollout(env, batch, recipe::Feedback::kTeacher);
    std::int64_t causal_params = 0;
    for (const auto& p : agent.model()->named_parameters())
      if (p.key().rfind("causal.", 0) == 0) causal_params += p.value().numel();
    if (!causal) {
      EXPECT_EQ(losses.causal.item<double>(), 0.0);
      EXPECT_EQ(causal_params, 0);
      EXPECT_EQ(losses.total.item<double>(), losses.il.item<double>());
      continue;
    }
    EXPECT_GT(losses.causal.item<double>(), 0.0);
    EXPECT_GT(losses.causal_stats["causal_transitions"].get<std::int64_t>(), 0);
    // Teacher transitions exclude the stop step: every episode of length L moves L-1 times
    // at most... and at least once; the count is bounded by (steps x batch).
    EXPECT_LE(losses.causal_stats["causal_transitions"].get<std::int64_t>(),
              static_cast<std::int64_t>(losses.steps) * 8);
    EXPECT_NEAR(losses.total.item<double>(),
                losses.il.item<double>() + losses.causal.item<double>(), 1e-4);
    losses.total.backward();
    auto grad = agent.model()->causal->named_parameters()["predictor.weight"].grad();
    ASSERT_TRUE(grad.defined());
    EXPECT_GT(grad.abs().sum().item<double>(), 0.0);
  }
}

TEST_F(TinyWorld, ShortTrainingLowersLossAndBeatsRandomAgent) {
  auto dir = run_dir("learn");
  auto r = recipe({"train.iters=200", "train.val_interval=200", "train.batch_size=32",
                   "model.hidden=96", "model.word_embedding=32", "train.lr_schedule=linear",
                   "data.val_splits=[\"val_seen\"]", "data.max_val_episodes=8"});
  train::TrainOptions options;
  options.run_dir = dir;
  options.progress = false;
  auto summary = train::train_run(r, options);
  EXPECT_EQ(summary.iterations, 200);
  auto log = read_log(dir);
  double first = 0, last = 0;
  int n_first = 0, n_last = 0;
  for (const auto& line : log) {
    if (line["type"] != "train") continue;
    int it = line["iter"];
    if (it <= 10) first += line["loss_il"].get<double>(), ++n_first;
    if (it > 190) last += line["loss_il"].get<double>(), ++n_last;
  }
  ASSERT_EQ(n_first, 10);
  ASSERT_EQ(n_last, 10);
  EXPECT_LT(last / n_last, 0.8 * (first / n_first)) << "loss did not go down";

  // Greedy SR on the (48-path) training split beats the random agent's mean SR over 5 seeds:
  // the tiny world is too small to generalise from, but the agent must learn what it saw.
  auto eval_run = decode::evaluate_run(dir, "train", "last", "", "", false);
  // Named by checkpoint: the last one's results never pass for the selected one's.
  EXPECT_EQ(eval_run.results_path, dir + "/results_train_last.json");
  EXPECT_FALSE(fs::exists(dir + "/results_train.json"));
  EXPECT_THROW(decode::evaluate_run(dir, "train", "/tmp/elsewhere.pt", "", "", false), DataError);
  data::Dataset dataset(vln::test::tiny_world());
  graph::NavGraphSet graphs(dataset.connectivity_dir());
  auto episodes = dataset.load_episodes("train");
  eval::Evaluator evaluator(graphs, episodes, "train");
  double random_sr = 0;
  for (std::uint64_t seed = 1; seed <= 5; ++seed)
    random_sr += evaluator.evaluate(eval::random_agent(episodes, graphs, seed), "random")
                     .summary.success_rate /
                 5;
  std::cout << "train-split SR: trained " << eval_run.report.summary.success_rate << ", random "
            << random_sr << "; loss_il " << first / n_first << " -> " << last / n_last << "\n";
  EXPECT_GT(eval_run.report.summary.success_rate, random_sr)
      << "trained SR " << eval_run.report.summary.success_rate << " vs random " << random_sr;
  // The results file in the run dir scores identically.
  auto reread = evaluator.evaluate(eval::read_results(eval_run.results_path), "file");
  EXPECT_EQ(reread.summary.success_rate, eval_run.report.summary.success_rate);
  EXPECT_EQ(reread.summary.spl, eval_run.report.summary.spl);
  // decode_run hands on the graphs it decoded on (evaluate_run and vln_eval score with them
  // rather than reading the connectivity a second time): the dataset's own.
  auto decoded = decode::decode_run(dir, episodes, "last", "", "", false);
  ASSERT_TRUE(decoded.graphs);
  EXPECT_EQ(decoded.graphs->dir(), graphs.dir());
  EXPECT_EQ(eval::write_results(decoded.results), io::read_file(eval_run.results_path));

  // Test-time ablations decode the same checkpoint with one input removed, each into its own
  // results file. The trained policy reads both inputs, so some trajectories change; with the
  // instruction emptied, the three wordings of a path (same start and heading) decode alike.
  auto key = [](const eval::AgentResult& r) {
    std::string k;
    for (const auto& p : r.trajectory) k += p.viewpoint + "@" + std::to_string(p.heading) + " ";
    return k;
  };
  const auto as_trained = eval::read_results(eval_run.results_path);
  for (const std::string input : {"vision", "language"}) {
    auto ablated = decode::evaluate_run(dir, "train", "last", "", "", false, input);
    EXPECT_EQ(ablated.results_path, dir + "/results_train_last_no_" + input + ".json");
    const auto results = eval::read_results(ablated.results_path);
    ASSERT_EQ(results.size(), as_trained.size());
    int changed = 0;
    std::map<std::string, std::set<std::string>> per_path;  // path id -> distinct trajectories
    for (std::size_t i = 0; i < results.size(); ++i) {
      ASSERT_EQ(results[i].instr_id, as_trained[i].instr_id);
      changed += key(results[i]) != key(as_trained[i]);
      per_path[results[i].instr_id.substr(0, results[i].instr_id.rfind('_'))].insert(
          key(results[i]));
    }
    EXPECT_GT(changed, 0) << "removing " << input << " changed no trajectory";
    if (input == "language") {
      for (const auto& [path, trajectories] : per_path) {
        EXPECT_EQ(trajectories.size(), 1u) << path;
      }
    }
  }
  EXPECT_THROW(decode::evaluate_run(dir, "train", "last", "", "", false, "colour"), DataError);
  fs::remove_all(dir);
}

// The selected checkpoint is the one the stated rule picks from the logged validations of the
// selection split, and log.jsonl closes with a record naming it beside the last validation.
TEST_F(TinyWorld, SelectionFollowsTheStatedRuleAndLogsTheLastValidation) {
  auto dir = run_dir("select");
  train::TrainOptions options;
  options.run_dir = dir;
  options.progress = false;
  auto summary = train::train_run(recipe({"train.iters=16"}), options);
  std::optional<train::ValidationScore> expected;
  train::ValidationScore last;
  int validations = 0;
  json selection;
  for (const auto& line : read_log(dir)) {
    if (line["type"] == "selection") selection = line;
    if (line["type"] != "val" || line["split"] != "val_unseen") continue;
    last = {line["iter"].get<std::int64_t>(), line["sr"].get<double>(), line["ne"].get<double>(),
            line["episodes"].get<std::int64_t>()};
    ++validations;
    if (train::replaces_selected(last, expected)) expected = last;
  }
  ASSERT_EQ(validations, 4);
  ASSERT_TRUE(expected);
  EXPECT_EQ(summary.best_iteration, expected->iteration);
  EXPECT_EQ(summary.best_sr, expected->success_rate);
  EXPECT_EQ(summary.last_validated_iteration, 16);
  EXPECT_EQ(train::read_checkpoint_state(dir + "/checkpoints/best_val_unseen.pt").iteration,
            expected->iteration);
  ASSERT_TRUE(selection.is_object()) << "no selection record in log.jsonl";
  EXPECT_EQ(selection["selected"]["iteration"], expected->iteration);
  EXPECT_EQ(selection["last"]["iteration"], 16);
  EXPECT_EQ(selection["last"]["ne"].get<double>(), last.nav_error);
  EXPECT_EQ(selection["rule"], train::kSelectionRule);
  // run.json names the kernels and BLAS the numbers came from.
  const auto run = io::read_json(dir + "/run.json");
  EXPECT_NE(run["build"]["torch_cpu_capability"], "unknown");
  EXPECT_EQ(run["build"]["blas"]["library"], "OpenBLAS");
  fs::remove_all(dir);
}

TEST_F(TinyWorld, ResumeGivesTheUninterruptedResult) {
  // Student forcing + dropout + causal module: every RNG stream and the optimiser matter.
  auto r = recipe({"train.feedback=sample", "causal.enabled=true", "train.lr_schedule=linear"});
  auto straight = run_dir("straight"), resumed = run_dir("resumed");
  train::TrainOptions a;
  a.run_dir = straight;
  a.progress = false;
  train::train_run(r, a);

  train::TrainOptions b = a;
  b.run_dir = resumed;
  b.stop_after = 6;  // interrupted between checkpoints (val_interval 4)
  EXPECT_EQ(train::train_run(r, b).iterations, 6);
  EXPECT_EQ(train::read_checkpoint_state(resumed + "/checkpoints/last.pt").iteration, 6);
  // Without --resume an existing run is refused.
  b.stop_after = -1;
  EXPECT_THROW(train::train_run(r, b), DataError);
  b.resume = true;
  EXPECT_EQ(train::train_run(r, b).iterations, 12);

  auto pa = parameters_of(straight + "/checkpoints/last.pt", r);
  auto pb = parameters_of(resumed + "/checkpoints/last.pt", r);
  ASSERT_EQ(pa.size(), pb.size());
  for (std::size_t i = 0; i < pa.size(); ++i) EXPECT_TRUE(torch::equal(pa[i], pb[i])) << i;
  // The logs agree line by line (the resumed log has no duplicate iterations).
  auto la = read_log(straight), lb = read_log(resumed);
  ASSERT_EQ(la.size(), lb.size());
  for (std::size_t i = 0; i < la.size(); ++i) EXPECT_EQ(la[i], lb[i]) << i;
  // So are their pictures: curves.png is drawn from the log at every validation; with the
  // causal module it has four panels (imitation loss, causal loss, causal diagnostics,
  // validation) of 800 x 300.
  const std::string curves = io::read_file(straight + "/curves.png");
  EXPECT_EQ(curves, io::read_file(resumed + "/curves.png"));
  ASSERT_GT(curves.size(), 24u);
  auto be32 = [&](std::size_t at) {
    std::uint32_t v = 0;
    for (std::size_t k = 0; k < 4; ++k) v = v << 8 | static_cast<unsigned char>(curves[at + k]);
    return v;
  };
  EXPECT_EQ(curves.substr(1, 3), "PNG");
  EXPECT_EQ(be32(16), 800u);   // IHDR width
  EXPECT_EQ(be32(20), 1200u);  // IHDR height
  // A log line that is not a record is an error naming the log and the line.
  const std::string bad_log = straight + "/bad_log.jsonl";
  io::write_file_atomic(bad_log, io::read_file(straight + "/log.jsonl") + "{\"type\": \"val\"}\n");
  try {
    train::write_training_curves(bad_log, straight + "/bad.png");
    FAIL() << "accepted a log line without iter";
  } catch (const DataError& e) {
    EXPECT_EQ(e.field(), "iter");
    EXPECT_NE(std::string(e.what()).find("line " + std::to_string(la.size() + 1)),
              std::string::npos)
        << e.what();
  }

  // Resuming with a different recipe value is refused, naming the key.
  auto changed = recipe({"train.feedback=sample", "causal.enabled=true", "train.lr_schedule=linear",
                         "train.lr=0.01"});
  try {
    train::train_run(changed, b);
    FAIL() << "accepted a changed recipe";
  } catch (const DataError& e) {
    EXPECT_EQ(e.field(), "train.lr");
  }
  fs::remove_all(straight);
  fs::remove_all(resumed);
}

// --resume refuses any changed key (train.iters too: its linear schedule would jump) unless
// --allow-change names it; an accepted change updates recipe.json and is recorded in run.json
// and log.jsonl with the iteration it took effect at.
TEST_F(TinyWorld, ResumeRefusesChangedKeysUnlessAllowed) {
  auto dir = run_dir("changed");
  train::TrainOptions o;
  o.run_dir = dir;
  o.progress = false;
  o.stop_after = 4;
  train::train_run(recipe({"train.iters=8", "train.lr_schedule=linear"}), o);
  o.stop_after = -1;
  o.resume = true;
  auto longer = recipe({"train.iters=12", "train.lr_schedule=linear"});
  try {
    train::train_run(longer, o);
    FAIL() << "resumed with a changed train.iters";
  } catch (const DataError& e) {
    EXPECT_EQ(e.field(), "train.iters");
    EXPECT_NE(std::string(e.what()).find("--allow-change train.iters"), std::string::npos)
        << e.what();
  }
  EXPECT_EQ(io::read_json(dir + "/recipe.json")["train"]["iters"], 8);
  o.allow_change = {"train.iters"};
  auto two_changes = recipe({"train.iters=12", "train.lr_schedule=linear", "train.lr=0.002"});
  try {
    train::train_run(two_changes, o);
    FAIL() << "resumed with a changed train.lr that was not allowed";
  } catch (const DataError& e) {
    EXPECT_EQ(e.field(), "train.lr");
  }
  o.allow_change = {"train.iterz"};
  EXPECT_THROW(train::train_run(longer, o), DataError);

  o.allow_change = {"train.iters"};
  EXPECT_EQ(train::train_run(longer, o).iterations, 12);
  EXPECT_EQ(io::read_json(dir + "/recipe.json"), longer.resolved);
  const auto run = io::read_json(dir + "/run.json");
  ASSERT_EQ(run["resume_changes"].size(), 1u) << run.dump();
  EXPECT_EQ(run["resume_changes"][0],
            (json{{"key", "train.iters"}, {"old", 8}, {"new", 12}, {"iteration", 4}}));
  int recorded = 0;
  std::int64_t previous = 0;
  for (const auto& line : read_log(dir)) {
    if (line["type"] == "recipe_change") {
      ++recorded;
      EXPECT_EQ(line["iter"], 4);
      EXPECT_EQ(line["key"], "train.iters");
      EXPECT_EQ(line["new"], 12);
    }
    if (line["type"] != "train") continue;
    EXPECT_EQ(line["iter"].get<std::int64_t>(), previous + 1);
    previous = line["iter"];
  }
  EXPECT_EQ(recorded, 1);
  EXPECT_EQ(previous, 12);
  fs::remove_all(dir);
}

TEST_F(TinyWorld, CheckpointThatDoesNotMatchIsRefused) {
  auto dir = run_dir("mismatch");
  auto r = recipe({"train.iters=4"});
  train::TrainOptions o;
  o.run_dir = dir;
  o.progress = false;
  train::train_run(r, o);
  // Same run dir, recipe edited to another size: eval must refuse the checkpoint.
  auto edited = io::read_json(dir + "/recipe.json");
  edited["model"]["hidden"] = 32;
  io::write_file_atomic(dir + "/recipe.json", edited.dump(2));
  try {
    decode::evaluate_run(dir, "val_seen", "last", "", "", false);
    FAIL() << "accepted";
  } catch (const DataError& e) {
    EXPECT_EQ(e.field(), "signature.model.hidden");
    EXPECT_NE(std::string(e.what()).find("24"), std::string::npos) << e.what();
  }
  // A different feature setting (no-vision): the first differing key (keys in order) is the
  // dataset fingerprint, which names the feature set.
  edited["model"]["hidden"] = 24;
  edited["data"]["features"] = "";
  io::write_file_atomic(dir + "/recipe.json", edited.dump(2));
  try {
    decode::evaluate_run(dir, "val_seen", "last", "", "", false);
    FAIL() << "accepted";
  } catch (const DataError& e) {
    EXPECT_EQ(e.field(), "signature.dataset_fingerprint");
    EXPECT_NE(std::string(e.what()).find("no-vision"), std::string::npos) << e.what();
  }
  fs::remove_all(dir);
}

namespace {
// The tensor payloads of a torch archive: its zip entries named ".../data/N" (stored
// uncompressed), as (offset, size) of the bytes inside the file. The local headers leave the
// sizes to a trailing descriptor, so the entries are read from the central directory.
std::vector<std::pair<std::size_t, std::size_t>> tensor_payloads(const std::string& zip) {
  auto u16 = [&](std::size_t at) {
    return static_cast<std::size_t>(static_cast<unsigned char>(zip[at]) |
                                    static_cast<unsigned char>(zip[at + 1]) << 8);
  };
  auto u32 = [&](std::size_t at) { return u16(at) | u16(at + 2) << 16; };
  const std::size_t end_record = zip.rfind("PK\x05\x06");
  if (end_record == std::string::npos) return {};
  std::vector<std::pair<std::size_t, std::size_t>> out;
  std::size_t at = u32(end_record + 16);  // first central directory entry
  for (std::size_t n = u16(end_record + 10); n > 0; --n) {
    const std::size_t size = u32(at + 20), name_length = u16(at + 28);
    const std::size_t header = u32(at + 42);
    const std::string name = zip.substr(at + 46, name_length);
    const std::size_t data = header + 30 + u16(header + 26) + u16(header + 28);
    if (name.find("/data/") != std::string::npos && size > 0) out.emplace_back(data, size);
    at += 46 + name_length + u16(at + 30) + u16(at + 32);
  }
  return out;
}
}  // namespace

// A checkpoint whose tensor bytes were changed after saving is refused, naming the file and the
// part that differs; the intact file loads.
TEST_F(TinyWorld, CorruptedCheckpointTensorsAreRefused) {
  auto dir = run_dir("corrupt");
  auto r = recipe({"train.iters=4"});
  train::TrainOptions o;
  o.run_dir = dir;
  o.progress = false;
  train::train_run(r, o);
  const std::string last = dir + "/checkpoints/last.pt";
  const std::string file = io::read_file(last);
  // The file: a 24-byte envelope (magic, archive length, XXH3 of the archive), then the archive.
  ASSERT_EQ(file.substr(0, 8), "VLNCKPT1");
  const std::string intact = file.substr(24);
  {  // Any flipped byte of the file is refused by the envelope, before LibTorch reads it.
    for (std::size_t at : {std::size_t{30}, file.size() / 2, file.size() - 1}) {
      std::string damaged = file;
      damaged[at] ^= 0x10;
      io::write_file_atomic(dir + "/checkpoints/damaged.pt", damaged);
      try {
        train::read_checkpoint_state(dir + "/checkpoints/damaged.pt");
        ADD_FAILURE() << "accepted a checkpoint with a flipped byte at " << at;
      } catch (const DataError& e) {
        EXPECT_EQ(e.field(), "checksum") << e.what();
      }
    }
    io::write_file_atomic(dir + "/checkpoints/damaged.pt", file.substr(0, file.size() - 7));
    EXPECT_THROW(train::read_checkpoint_state(dir + "/checkpoints/damaged.pt"), DataError);
  }
  // Below, bare archives (as files written before the envelope): the per-tensor checksums.
  EXPECT_TRUE(train::read_checkpoint_state(last).checksums["modules"].contains("model"));
  agents::Workspace ws(r, dir + "/tokenizer.txt");
  agents::Seq2SeqAgent agent(ws, torch::kCPU);
  EXPECT_NO_THROW(
      train::load_checkpoint(last, agent.signature(), agent.modules(), agent.optimizers(), true));
  {  // A checkpoint of the format before the agent interface is refused, naming the format.
    auto state = train::read_checkpoint_state(last);
    torch::serialize::OutputArchive archive, model_archive;
    agent.model()->save(model_archive);
    archive.write("model", model_archive);
    json meta = {{"format", "vln-checkpoint-1"},
                 {"iteration", state.iteration},
                 {"signature", state.signature},
                 {"trainer", state.trainer},
                 {"recipe", state.recipe}};
    archive.write("meta", c10::IValue(meta.dump()));
    archive.save_to(dir + "/checkpoints/old.pt");
    try {
      train::load_checkpoint(dir + "/checkpoints/old.pt", agent.signature(), agent.modules(), {},
                             false);
      ADD_FAILURE() << "accepted a vln-checkpoint-1 file";
    } catch (const DataError& e) {
      EXPECT_EQ(e.field(), "format");
      EXPECT_NE(std::string(e.what()).find("retrain"), std::string::npos) << e.what();
    }
  }
  {  // A checkpoint of another agent configuration is refused, naming the differing key.
    auto other = agent.signature();
    other["model"]["hidden"] = 7;
    try {
      train::load_checkpoint(last, other, agent.modules(), {}, false);
      ADD_FAILURE() << "accepted a checkpoint with another signature";
    } catch (const DataError& e) {
      EXPECT_EQ(e.field(), "signature.model.hidden") << e.what();
    }
  }

  const auto payloads = tensor_payloads(intact);
  ASSERT_GE(payloads.size(), 10u);  // parameters and Adam moments
  std::map<std::string, int> refused;
  for (const auto& [offset, size] : payloads) {
    std::string corrupted = intact;
    corrupted[offset + size / 2] ^= 0x40;  // one bit of one float
    const std::string path = dir + "/checkpoints/corrupted.pt";
    io::write_file_atomic(path, corrupted);
    try {
      train::load_checkpoint(path, agent.signature(), agent.modules(), agent.optimizers(), true);
      ADD_FAILURE() << "accepted a checkpoint with a flipped byte at " << offset + size / 2;
    } catch (const DataError& e) {
      EXPECT_EQ(e.file(), path);
      EXPECT_NE(std::string(e.what()).find("corrupted"), std::string::npos) << e.what();
      ++refused[e.field()];
    }
  }
  std::cout << payloads.size() << " tensor payloads corrupted one at a time, refused by:";
  for (const auto& [field, count] : refused) std::cout << " " << field << " " << count;
  std::cout << "\n";
  EXPECT_GT(refused["checksums.modules.model"], 0);
  EXPECT_GT(refused["checksums.optimizers.optimizer"], 0);
  // Decoding loads the model only: a flipped parameter byte is refused there too.
  std::string corrupted = intact;
  corrupted[payloads.front().first] ^= 0x01;
  io::write_file_atomic(dir + "/checkpoints/last.pt", corrupted);
  try {
    decode::evaluate_run(dir, "val_seen", "last", "", "", false);
    FAIL() << "evaluated a corrupted checkpoint";
  } catch (const DataError& e) {
    EXPECT_EQ(e.file(), last);
  }
  fs::remove_all(dir);
}

namespace {
// Teacher-forced loss of `episodes` with dropout off and a fixed seed: a function of the
// model and of what it is fed only.
double eval_loss(agents::Seq2SeqAgent& agent, const agents::Workspace& ws,
                 const data::FeatureStore* features,
                 const std::vector<const data::Episode*>& episodes) {
  sim::LowLevelEnv env(ws.nav_cache, features, episodes.size());
  agent.model()->eval();
  torch::manual_seed(5);
  return agent.train_rollout(env, episodes, recipe::Feedback::kTeacher).total.item<double>();
}

std::string trajectory_key(const eval::AgentResult& r) {
  std::string k;
  for (const auto& p : r.trajectory)
    k += p.viewpoint + "@" + std::to_string(p.heading) + "," + std::to_string(p.elevation) + " ";
  return k;
}

std::vector<const data::Episode*> first_episodes(const agents::Workspace& ws, std::size_t n) {
  std::vector<const data::Episode*> out;
  for (std::size_t i = 0; i < n; ++i) out.push_back(&ws.train_episodes[i]);
  return out;
}
}  // namespace

// ablation.zero_vision: the model sees zeros, so its loss and decisions do not depend on the
// features at all (the same with every feature negated and shifted); without it they do.
TEST_F(TinyWorld, ZeroVisionHidesTheFeaturesFromTheModel) {
  for (bool zero : {false, true}) {
    auto r = recipe({std::string("ablation.zero_vision=") + (zero ? "true" : "false")});
    agents::Workspace ws(r);
    ASSERT_GT(ws.feature_dim(), 0);
    data::FeatureStore other(ws.features->dim());
    const std::size_t floats = static_cast<std::size_t>(ws.features->dim()) * 36;
    for (std::size_t row = 0; row < ws.features->size(); ++row) {
      std::vector<float> views(ws.features->row(row), ws.features->row(row) + floats);
      for (auto& v : views) v = 1.0f - 3.0f * v;
      other.add(ws.features->scan(row), ws.features->viewpoint(row), views.data());
    }
    agents::Seq2SeqAgent agent(ws, torch::kCPU);
    const auto batch = first_episodes(ws, 8);
    const double real = eval_loss(agent, ws, ws.features.get(), batch);
    const double changed = eval_loss(agent, ws, &other, batch);
    sim::LowLevelEnv env_real(ws.nav_cache, ws.features.get(), 8),
        env_other(ws.nav_cache, &other, 8);
    const auto decoded_real = agent.decode_greedy(env_real, batch);
    const auto decoded_other = agent.decode_greedy(env_other, batch);
    ASSERT_EQ(decoded_real.size(), 8u);
    if (zero) {
      EXPECT_EQ(real, changed) << "zero_vision let the features through";
      for (std::size_t i = 0; i < batch.size(); ++i)
        EXPECT_EQ(trajectory_key(decoded_real[i]), trajectory_key(decoded_other[i])) << i;
    } else {
      EXPECT_NE(real, changed) << "the model does not read the features";
    }
  }
}

// ablation.empty_instruction: every wording of a path is encoded as <EOS> alone, so the three
// wordings of a path (same start, heading and teacher) give the same loss and decode alike;
// without it the wordings give different losses.
TEST_F(TinyWorld, EmptyInstructionMakesTheWordingsOfAPathAlike) {
  for (bool empty : {false, true}) {
    auto r = recipe({std::string("ablation.empty_instruction=") + (empty ? "true" : "false")});
    agents::Workspace ws(r);
    agents::Seq2SeqAgent agent(ws, torch::kCPU);
    std::map<std::int64_t, std::vector<const data::Episode*>> wordings;
    for (const auto& e : ws.train_episodes) wordings[e.path_id].push_back(&e);
    const auto& path = wordings.begin()->second;
    ASSERT_EQ(path.size(), 3u);
    std::set<double> losses;
    std::set<std::vector<std::int64_t>> encodings;
    for (const auto* e : path) {
      losses.insert(eval_loss(agent, ws, ws.features.get(), {e}));
      encodings.insert(agent.encode(e->instruction));
    }
    if (!empty) {
      EXPECT_EQ(encodings.size(), 3u);
      EXPECT_EQ(losses.size(), 3u) << "the wordings of a path gave equal losses";
      continue;
    }
    EXPECT_EQ(encodings, (std::set<std::vector<std::int64_t>>{{2}}));
    EXPECT_EQ(losses.size(), 1u);
    sim::LowLevelEnv env(ws.nav_cache, ws.features.get(), 3);
    const auto decoded = agent.decode_greedy(env, path);
    EXPECT_EQ(trajectory_key(decoded[0]), trajectory_key(decoded[1]));
    EXPECT_EQ(trajectory_key(decoded[0]), trajectory_key(decoded[2]));
  }
}

// No-vision mode: no features are loaded and the decoder's LSTM takes the action embedding
// alone (8 inputs), where with features it takes 8 + the feature dimension. Sentencepiece: the
// vocabulary has the asked size and instructions become several pieces.
TEST_F(TinyWorld, NoVisionDecoderAndSentencepieceTokenizer) {
  auto input_width = [](agents::Seq2SeqAgent& agent) {
    return agent.model()->named_parameters()["decoder.lstm.weight_ih"].size(1);
  };
  agents::Workspace vision(recipe());
  agents::Seq2SeqAgent with(vision, torch::kCPU);
  EXPECT_EQ(input_width(with), 8 + vision.feature_dim());
  agents::Workspace blind(recipe({"data.features=\"\""}));
  EXPECT_EQ(blind.feature_dim(), 0);
  EXPECT_EQ(blind.features, nullptr);
  agents::Seq2SeqAgent without(blind, torch::kCPU);
  EXPECT_EQ(input_width(without), 8);
  const auto batch = first_episodes(blind, 4);
  EXPECT_TRUE(std::isfinite(eval_loss(without, blind, nullptr, batch)));
  sim::LowLevelEnv env(blind.nav_cache, nullptr, 4);
  const auto decoded = without.decode_greedy(env, batch);
  ASSERT_EQ(decoded.size(), 4u);
  EXPECT_EQ(decoded[0].trajectory.front().viewpoint, batch[0]->path.front());

  agents::Workspace pieces(recipe({"tokenizer.kind=sentencepiece", "tokenizer.vocab_size=60"}));
  EXPECT_EQ(pieces.tokenizer->kind(), "sentencepiece");
  EXPECT_EQ(pieces.tokenizer->vocab_size(), 60);
  agents::Seq2SeqAgent spm(pieces, torch::kCPU);
  EXPECT_GT(spm.encode(pieces.train_episodes[0].instruction).size(), 3u);
}

// A learning rate that overflows the parameters makes the loss NaN: training stops at that
// iteration with an error naming it and train.lr, the last checkpoint as it was, and log.jsonl
// still a log (no null losses).
TEST_F(TinyWorld, DivergenceStopsNamingTheIterationAndLearningRate) {
  auto dir = run_dir("diverge");
  train::TrainOptions o;
  o.run_dir = dir;
  o.progress = false;
  auto r = recipe({"train.lr=1e37", "train.val_interval=1"});
  try {
    train::train_run(r, o);
    FAIL() << "trained through a diverged loss";
  } catch (const DataError& e) {
    std::cout << e.what() << "\n";
    EXPECT_EQ(e.file(), "--set");
    EXPECT_EQ(e.field(), "train.lr");
    EXPECT_EQ(e.record(), "train.lr=1e37");
    EXPECT_NE(std::string(e.what()).find("at iteration 2:"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("diverged"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("1e+37"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("iteration 1) is left as it was"), std::string::npos)
        << e.what();
  }
  EXPECT_EQ(train::read_checkpoint_state(dir + "/checkpoints/last.pt").iteration, 1);
  auto log = read_log(dir);
  ASSERT_FALSE(log.empty());
  for (const auto& line : log) {
    if (line["type"] == "train") {
      EXPECT_TRUE(line["loss_total"].is_number()) << line.dump();
    }
  }
  EXPECT_EQ(log.back()["iter"], 1);
  fs::remove_all(dir);
}

// An empty validation or training split is refused before training, naming the split file.
TEST_F(TinyWorld, EmptySplitsAreRefusedBeforeTraining) {
  auto data = run_dir("empty_split_data");
  fs::create_directories(data);
  for (const char* split : {"R2R_train.json", "R2R_val_unseen.json"})
    fs::copy_file(vln::test::tiny_world() + "/" + split, data + "/" + split);
  io::write_file_atomic(data + "/R2R_val_seen.json", "[]\n");
  const std::vector<std::string> elsewhere = {
      "data.dir=\"" + data + "\"",
      "data.connectivity=\"" + vln::test::tiny_world() + "/connectivity\"",
      "data.features=\"" + vln::test::tiny_world() + "/features/synthetic.tsv\""};
  auto with = [&](std::vector<std::string> extra) {
    extra.insert(extra.begin(), elsewhere.begin(), elsewhere.end());
    return recipe(extra);
  };
  auto dir = run_dir("empty_split");
  train::TrainOptions o;
  o.run_dir = dir;
  o.progress = false;
  try {
    train::train_run(with({}), o);
    FAIL() << "trained with an empty validation split";
  } catch (const DataError& e) {
    EXPECT_EQ(e.file(), data + "/R2R_val_seen.json") << e.what();
    EXPECT_EQ(e.field(), "val_seen");
  }
  EXPECT_FALSE(fs::exists(dir + "/checkpoints/last.pt"));
  EXPECT_FALSE(fs::exists(dir + "/log.jsonl"));
  fs::remove_all(dir);
  try {
    train::train_run(with({"data.train_split=val_seen", "data.val_splits=[\"val_unseen\"]"}), o);
    FAIL() << "trained on an empty split";
  } catch (const DataError& e) {
    EXPECT_EQ(e.file(), data + "/R2R_val_seen.json") << e.what();
  }
  fs::remove_all(dir);
  fs::remove_all(data);
}

// A run dir another trainer holds is refused, for a new run and for --resume, naming the pid;
// once released it trains. flock is per open file description, so a lock taken here blocks
// train_run in the same process as it blocks a second vln_train.
TEST_F(TinyWorld, LockedRunDirIsRefused) {
  auto dir = run_dir("locked");
  train::TrainOptions o;
  o.run_dir = dir;
  o.progress = false;
  auto r = recipe({"train.iters=4"});
  const std::string in_use = "run dir is in use by pid " + std::to_string(::getpid());
  {
    fs::create_directories(dir);
    train::RunLock holder(dir);
    EXPECT_THROW(train::RunLock second(dir), DataError);
    for (bool resume : {false, true}) {
      o.resume = resume;
      try {
        train::train_run(r, o);
        FAIL() << "trained in a locked run dir (resume " << resume << ")";
      } catch (const DataError& e) {
        EXPECT_EQ(e.file(), dir);
        EXPECT_NE(std::string(e.what()).find(in_use), std::string::npos) << e.what();
      }
    }
    EXPECT_FALSE(fs::exists(dir + "/checkpoints/last.pt"));
  }
  o.resume = false;
  EXPECT_EQ(train::train_run(r, o).iterations, 4);
  train::RunLock after(dir);  // train_run released it
  fs::remove_all(dir);
}

namespace {
// Every file under `dir` (relative path -> content hash).
std::map<std::string, std::uint64_t> file_hashes(const std::string& dir) {
  std::map<std::string, std::uint64_t> out;
  for (const auto& entry : fs::recursive_directory_iterator(dir))
    if (entry.is_regular_file())
      out[fs::relative(entry.path(), dir).string()] =
          stable_hash(io::read_file(entry.path().string()));
  return out;
}
}  // namespace

// Training writes nothing into the dataset: with a sentencepiece tokenizer (which used to be
// stored in <data>/tokenizers/) every file of the world is unchanged, and the run dir keeps the
// tokenizer, with which the run evaluates.
TEST_F(TinyWorld, TrainingLeavesTheDatasetUnchanged) {
  const auto before = file_hashes(vln::test::tiny_world());
  auto dir = run_dir("readonly_data");
  train::TrainOptions o;
  o.run_dir = dir;
  o.progress = false;
  auto r = recipe({"train.iters=4", "tokenizer.kind=sentencepiece", "tokenizer.vocab_size=60"});
  train::train_run(r, o);
  EXPECT_EQ(file_hashes(vln::test::tiny_world()), before);
  EXPECT_FALSE(fs::exists(vln::test::tiny_world() + "/tokenizers"));
  ASSERT_TRUE(fs::exists(dir + "/tokenizer.model"));
  EXPECT_NO_THROW(decode::evaluate_run(dir, "val_seen", "last", "", "", false));
  EXPECT_EQ(file_hashes(vln::test::tiny_world()), before);
  fs::remove_all(dir);
}

TEST(EpisodeBatcher, DeterministicWrapAroundAndRestore) {
  train::EpisodeBatcher a(5, 7), b(5, 7);
  auto first = a.next(3);
  auto second = a.next(3);  // 2 from epoch 0 + 1 from epoch 1
  std::vector<std::size_t> epoch0(first);
  epoch0.insert(epoch0.end(), second.begin(), second.begin() + 2);
  std::sort(epoch0.begin(), epoch0.end());
  EXPECT_EQ(epoch0, (std::vector<std::size_t>{0, 1, 2, 3, 4}));
  EXPECT_EQ(b.next(3), first);
  train::EpisodeBatcher c(5, 7);
  c.restore(a.state());
  EXPECT_EQ(c.next(4), a.next(4));
  EXPECT_THROW(train::EpisodeBatcher(6, 7).restore(a.state()), DataError);
}

// Real R2R graphs and instructions in no-vision mode: the whole pipeline runs (2 iterations).
TEST(TrainerR2R, NoVisionSmoke) {
  std::string r2r = std::string(VLN_SHARED_DATA) + "/r2r";
  if (!fs::exists(r2r + "/R2R_train.json")) GTEST_SKIP() << "real R2R data not found at " << r2r;
  auto r = recipe::parse_recipe(
      json::object(), "r2r smoke",
      {"data.dir=\"" + r2r + "\"",
       "data.connectivity=\"" + std::string(VLN_SHARED_DATA) + "/connectivity\"",
       "data.max_train_episodes=200", "data.max_val_episodes=8", "model.hidden=16",
       "model.word_embedding=8", "model.action_embedding=4", "train.batch_size=4", "train.iters=2",
       "train.val_interval=2"});
  auto dir = (fs::temp_directory_path() / ("vln_train_r2r_" + std::to_string(::getpid()))).string();
  fs::remove_all(dir);
  train::TrainOptions o;
  o.run_dir = dir;
  o.progress = false;
  auto summary = train::train_run(r, o);
  EXPECT_EQ(summary.iterations, 2);
  auto run = io::read_json(dir + "/run.json");
  EXPECT_EQ(run["signature"]["feature_dim"], 0);
  EXPECT_EQ(run["train_episodes"], 200);
  // Both validation splits were decoded once, at iteration 2, on exactly the 8 capped episodes;
  // the selection is that validation of val_unseen.
  std::map<std::string, json> validated;
  std::vector<json> train_lines;
  for (const auto& line : read_log(dir)) {
    if (line["type"] == "val") validated[line["split"]] = line;
    if (line["type"] == "train") train_lines.push_back(line);
  }
  ASSERT_EQ(validated.size(), 2u);
  for (const auto& [split, line] : validated) {
    EXPECT_EQ(line["iter"], 2) << split;
    EXPECT_EQ(line["episodes"], 8) << split;
    const double successes = line["sr"].get<double>() * 8;
    EXPECT_EQ(successes, std::round(successes)) << split << ": SR is not k/8";
  }
  EXPECT_EQ(summary.best_iteration, 2);
  EXPECT_EQ(summary.best_sr, validated["val_unseen"]["sr"].get<double>());
  EXPECT_EQ(summary.last_validated_sr, summary.best_sr);
  // An untrained policy is close to uniform over the 6 outputs: the first iteration's imitation
  // loss is about ln 6 = 1.79 nats per decoder step.
  ASSERT_EQ(train_lines.size(), 2u);
  const double per_step =
      train_lines[0]["loss_il"].get<double>() / train_lines[0]["steps"].get<double>();
  std::cout << "first imitation loss per step " << per_step << "\n";
  EXPECT_NEAR(per_step, std::log(6.0), 0.15);
  fs::remove_all(dir);
}
