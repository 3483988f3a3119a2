// Data-parallel training over Gloo on the loopback interface: 2 ranks x 16 episodes train the
// parameters 1 process x 32 does (dropout off; seq2seq and envdrop IL), --resume
// continues a 2-rank run, a killed rank
// ends the other with a clear error within a bounded time, and the environment and batch
// shards are checked.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "../common/tiny_world.hpp"
#include "vln/agents/agent.hpp"
#include "vln/agents/registry.hpp"
#include "vln/core/error.hpp"
#include "vln/train/checkpoint.hpp"
#include "vln/train/distributed.hpp"

namespace fs = std::filesystem;
using namespace vln;

namespace {

std::string temp_path(const std::string& name) {
  return (fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()))).string();
}

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

struct Result {
  int code;
  std::string output;
};

// vln_train with `args` (through the shell), its exit code and output.
Result run_train(const std::string& args) {
  const auto out = temp_path("vln_dist_out");
  const int status =
      std::system((std::string(VLN_TRAIN_BIN) + " " + args + " > " + out + " 2>&1").c_str());
  Result result{WIFEXITED(status) ? WEXITSTATUS(status) : -1, read_text(out)};
  fs::remove(out);
  return result;
}

// The seq2seq quick recipe shrunk to the tiny world: dropout off, teacher forcing and
// max_episode_len 3 (every tiny-world route is longer, so every row of every shard is active
// at every step and the per-step means of 2 x 16 average to the mean of 32), plain SGD (its
// update scales with the gradient, so a sum in place of the mean would show).
std::string common_args(int iters) {
  return std::string("--recipe ") + VLN_SOURCE_DIR + "/recipes/seq2seq_quick.json --data " +
         vln::test::tiny_world() +
         " --no-progress --set model.word_embedding=16 --set model.action_embedding=8"
         " --set model.hidden=24 --set model.dropout=0 --set train.batch_size=32"
         " --set train.feedback=teacher --set train.max_episode_len=3 --set train.optimizer=sgd"
         " --set train.lr=0.5 --set train.weight_decay=0 --set tokenizer.min_count=1"
         " --set train.threads=1 --set train.val_interval=10 --set train.iters=" +
         std::to_string(iters) +
         " --set 'data.val_splits=[\"val_seen\"]' --set data.max_val_episodes=4";
}

std::vector<torch::Tensor> trained_parameters(const std::string& run_dir) {
  auto recipe = recipe::load_recipe(run_dir + "/recipe.json");
  agents::Workspace ws(recipe, run_dir + "/tokenizer.txt");
  auto agent = agents::make_agent(ws, torch::kCPU);
  train::load_checkpoint(run_dir + "/checkpoints/last.pt", agent->signature(), agent->modules(), {},
                         false);
  std::vector<torch::Tensor> out;
  for (const auto& p : agent->parameters()) out.push_back(p.detach().clone());
  return out;
}

double largest_difference(const std::vector<torch::Tensor>& a,
                          const std::vector<torch::Tensor>& b) {
  EXPECT_EQ(a.size(), b.size());
  double largest = 0;
  for (std::size_t i = 0; i < a.size() && i < b.size(); ++i)
    largest = std::max(largest, (a[i] - b[i]).abs().max().item<double>());
  return largest;
}

class Distributed : public ::testing::Test {
 protected:
};

}  // namespace

TEST_F(Distributed, TwoRanksOfSixteenTrainWhatOneProcessOfThirtyTwoTrains) {
  const auto one = temp_path("vln_dist_one"), two = temp_path("vln_dist_two"),
             resumed = temp_path("vln_dist_resumed"), init = temp_path("vln_dist_init");
  for (const auto& dir : {one, two, resumed, init}) fs::remove_all(dir);
  auto single = run_train(common_args(20) + " --out " + one);
  ASSERT_EQ(single.code, 0) << single.output;
  auto pair = run_train(common_args(20) + " --nproc 2 --out " + two);
  ASSERT_EQ(pair.code, 0) << pair.output;
  auto untrained =
      run_train(common_args(20) + " --stop-after 1 --set train.lr=1e-12 --out " + init);
  ASSERT_EQ(untrained.code, 0) << untrained.output;

  const auto reference = trained_parameters(one);
  const double moved = largest_difference(reference, trained_parameters(init));
  const double apart = largest_difference(reference, trained_parameters(two));
  std::cout << "20 iterations moved the parameters by up to " << moved
            << "; 2 x 16 differs from 1 x 32 by up to " << apart << "\n";
  EXPECT_GT(moved, 1e-2);  // training moved them: the comparison below means something
  EXPECT_LT(apart, 1e-4);
  // Only rank 0 wrote the log, with the combined loss of each iteration.
  EXPECT_NE(read_text(two + "/log.jsonl").find("\"world_size\":2"), std::string::npos);

  // Stopped after 10 iterations and resumed to 20 with 2 ranks: the same parameters again.
  auto first = run_train(common_args(20) + " --nproc 2 --stop-after 10 --out " + resumed);
  ASSERT_EQ(first.code, 0) << first.output;
  auto second = run_train(common_args(20) + " --nproc 2 --resume --out " + resumed);
  ASSERT_EQ(second.code, 0) << second.output;
  EXPECT_LT(largest_difference(reference, trained_parameters(resumed)), 1e-4);
  for (const auto& dir : {one, two, resumed, init}) fs::remove_all(dir);
}

// EnvDrop's IL loss is summed over the batch and divided by the batch size (a fixed
// denominator), so the averaged gradients of 2 x 16 equal 1 x 32 for any episode lengths
// (max_episode_len 10 lets episodes end at different steps; a sum over ranks would double them).
TEST_F(Distributed, EnvDropImitationMatchesForAnyEpisodeLengths) {
  const std::string args =
      std::string("--recipe ") + VLN_SOURCE_DIR + "/recipes/envdrop_il_quick.json --data " +
      vln::test::tiny_world() +
      " --no-progress --set model.word_embedding=16 --set model.action_embedding=8"
      " --set model.hidden=24 --set model.dropout=0 --set model.feature_dropout=0"
      " --set train.batch_size=32 --set train.optimizer=sgd --set train.lr=0.02"
      " --set train.grad_clip=0 --set tokenizer.min_count=1 --set train.val_interval=10"
      " --set train.iters=10 --set 'data.val_splits=[\"val_seen\"]' --set data.max_val_episodes=4";
  const auto one = temp_path("vln_dist_envdrop_one"), two = temp_path("vln_dist_envdrop_two"),
             init = temp_path("vln_dist_envdrop_init");
  for (const auto& dir : {one, two, init}) fs::remove_all(dir);
  auto single = run_train(args + " --out " + one);
  ASSERT_EQ(single.code, 0) << single.output;
  auto pair = run_train(args + " --nproc 2 --out " + two);
  ASSERT_EQ(pair.code, 0) << pair.output;
  auto untrained = run_train(args + " --stop-after 1 --set train.lr=1e-12 --out " + init);
  ASSERT_EQ(untrained.code, 0) << untrained.output;
  const auto reference = trained_parameters(one);
  const double moved = largest_difference(reference, trained_parameters(init));
  const double apart = largest_difference(reference, trained_parameters(two));
  std::cout << "envdrop: 10 iterations moved the parameters by up to " << moved
            << "; 2 x 16 differs from 1 x 32 by up to " << apart << "\n";
  EXPECT_GT(moved, 1e-2);
  EXPECT_LT(apart, 1e-4);
  for (const auto& dir : {one, two, init}) fs::remove_all(dir);
}

TEST_F(Distributed, KillingOneRankEndsTheOtherWithAClearError) {
  const auto run_dir = temp_path("vln_dist_killed");
  fs::remove_all(run_dir);
  const std::string port = std::to_string(20000 + ::getpid() % 20000);
  std::vector<pid_t> ranks;
  for (int rank = 0; rank < 2; ++rank) {
    const std::string line =
        "RANK=" + std::to_string(rank) + " WORLD_SIZE=2 MASTER_ADDR=127.0.0.1 MASTER_PORT=" + port +
        " exec " + VLN_TRAIN_BIN + " " + common_args(1000000) + " --dist-timeout 30 --out " +
        run_dir + " > " + run_dir + ".rank" + std::to_string(rank) + " 2>&1";
    const pid_t pid = ::fork();
    if (pid == 0) {
      ::execl("/bin/sh", "sh", "-c", line.c_str(), static_cast<char*>(nullptr));
      ::_exit(127);
    }
    ranks.push_back(pid);
  }
  // Both train (rank 0 logs iterations), then rank 1 dies without a word.
  for (int waited = 0; read_text(run_dir + "/log.jsonl").find("\"iter\":3,") == std::string::npos;
       ++waited) {
    ASSERT_LT(waited, 6000) << read_text(run_dir + ".rank0");
    ::usleep(20000);
  }
  ASSERT_EQ(::kill(ranks[1], SIGKILL), 0);
  int status = 0;
  ::waitpid(ranks[1], &status, 0);
  const auto killed_at = std::chrono::steady_clock::now();
  bool ended = false;
  while (std::chrono::steady_clock::now() - killed_at < std::chrono::seconds(60)) {
    if (::waitpid(ranks[0], &status, WNOHANG) == ranks[0]) {
      ended = true;
      break;
    }
    ::usleep(20000);
  }
  if (!ended) {
    ::kill(ranks[0], SIGKILL);
    ::waitpid(ranks[0], &status, 0);
  }
  const auto seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - killed_at).count();
  const auto output = read_text(run_dir + ".rank0");
  ASSERT_TRUE(ended) << "rank 0 still ran 60 s after rank 1 died: " << output;
  std::cout << "rank 0 ended " << seconds << " s after rank 1 was killed\n";
  ASSERT_TRUE(WIFEXITED(status)) << output;
  EXPECT_EQ(WEXITSTATUS(status), 3) << output;
  EXPECT_NE(output.find("rank 0 of 2: "), std::string::npos) << output;
  EXPECT_NE(output.find("failed (another rank exited"), std::string::npos) << output;
  fs::remove_all(run_dir);
  fs::remove(run_dir + ".rank0");
  fs::remove(run_dir + ".rank1");
}

// SIGTERM to the --nproc launcher: it forwards it, the ranks agree to stop after the same
// iteration, rank 0 checkpoints it, the launcher exits 143, and --resume finishes the run.
TEST_F(Distributed, SigtermToTheLauncherStopsEveryRankAndResumeFinishes) {
  const auto run_dir = temp_path("vln_dist_sigterm");
  fs::remove_all(run_dir);
  const std::string line = "exec " + std::string(VLN_TRAIN_BIN) + " " + common_args(1000000) +
                           " --nproc 2 --out " + run_dir + " > " + run_dir + ".out 2>&1";
  const pid_t launcher = ::fork();
  if (launcher == 0) {
    ::execl("/bin/sh", "sh", "-c", line.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  for (int waited = 0; read_text(run_dir + "/log.jsonl").find("\"iter\":3,") == std::string::npos;
       ++waited) {
    ASSERT_LT(waited, 6000) << read_text(run_dir + ".out");
    ::usleep(20000);
  }
  ASSERT_EQ(::kill(launcher, SIGTERM), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(launcher, &status, 0), launcher);
  const auto output = read_text(run_dir + ".out");
  ASSERT_TRUE(WIFEXITED(status)) << output;
  EXPECT_EQ(WEXITSTATUS(status), 143) << output;
  EXPECT_NE(output.find("stopped by SIGTERM after iteration"), std::string::npos) << output;
  EXPECT_EQ(output.find("failed (another rank exited"), std::string::npos) << output;
  ASSERT_TRUE(fs::exists(run_dir + "/checkpoints/last.pt")) << output;
  auto resumed = run_train(common_args(40) +
                           " --allow-change train.iters --nproc 2 --resume --out " + run_dir);
  EXPECT_EQ(resumed.code, 0) << resumed.output;
  EXPECT_NE(resumed.output.find("trained 40 iterations"), std::string::npos) << resumed.output;
  fs::remove_all(run_dir);
  fs::remove(run_dir + ".out");
}

TEST_F(Distributed, NprocRefusesABatchThatDoesNotSplit) {
  auto result = run_train(common_args(2) + " --nproc 3 --out " + temp_path("vln_dist_split"));
  EXPECT_EQ(result.code, 2) << result.output;
  EXPECT_NE(result.output.find("train.batch_size"), std::string::npos) << result.output;
  EXPECT_NE(result.output.find("multiple of --nproc 3"), std::string::npos) << result.output;
}

TEST(DistributedEnvironment, ReadsTorchrunVariablesAndNamesBadOnes) {
  ::unsetenv("WORLD_SIZE");
  EXPECT_FALSE(train::distributed_from_environment().has_value());
  ::setenv("WORLD_SIZE", "4", 1);
  ::setenv("RANK", "2", 1);
  ::setenv("MASTER_ADDR", "10.0.0.7", 1);
  ::setenv("MASTER_PORT", "29611", 1);
  auto config = train::distributed_from_environment();
  ASSERT_TRUE(config.has_value());
  EXPECT_EQ(config->rank, 2);
  EXPECT_EQ(config->world_size, 4);
  EXPECT_EQ(config->master_addr, "10.0.0.7");
  EXPECT_EQ(config->master_port, 29611);
  ::setenv("RANK", "4", 1);
  try {
    train::distributed_from_environment();
    ADD_FAILURE() << "RANK 4 of 4 accepted";
  } catch (const DataError& e) {
    EXPECT_EQ(e.field(), "RANK");
  }
  ::setenv("RANK", "1", 1);
  ::setenv("MASTER_PORT", "http", 1);
  EXPECT_THROW(train::distributed_from_environment(), DataError);
  for (const char* name : {"WORLD_SIZE", "RANK", "MASTER_ADDR", "MASTER_PORT"}) ::unsetenv(name);
}

TEST(DistributedShards, EachRankTakesItsPartOfEveryBatch) {
  using Positions = std::vector<std::size_t>;
  EXPECT_EQ(train::shard_positions(4, 1, 0, 2), (Positions{0, 1}));
  EXPECT_EQ(train::shard_positions(4, 1, 1, 2), (Positions{2, 3}));
  // EnvDrop's two batches per step: a rank's part of each.
  EXPECT_EQ(train::shard_positions(4, 2, 1, 2), (Positions{2, 3, 6, 7}));
  EXPECT_EQ(train::shard_positions(6, 1, 2, 3), (Positions{4, 5}));
}
