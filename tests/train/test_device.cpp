// Every agent kind keeps its tensors on the recipe's device: parameters, gradients, buffers,
// optimiser state and the losses a step returns, after training steps and a decode, with the
// device given explicitly (cpu here; cuda too where this LibTorch has it). On a CPU-only
// LibTorch a tensor made without a device is on the CPU as well, so this run cannot catch
// one; the agents' factory calls are audited for that instead (docs/distributed.md), and a
// CUDA build runs the same test on cuda. `cuda` without CUDA is a DataError naming
// train.device.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <vector>

#include "../common/tiny_world.hpp"
#include "vln/agents/agent.hpp"
#include "vln/agents/registry.hpp"
#include "vln/core/error.hpp"
#include "vln/train/device_check.hpp"
#include "vln/train/runtime.hpp"

namespace fs = std::filesystem;
using namespace vln;

namespace {

recipe::Recipe make_recipe(const std::vector<std::string>& extra) {
  std::vector<std::string> sets = {"data.dir=\"" + vln::test::tiny_world() + "\"",
                                   "data.features=synthetic",
                                   "model.word_embedding=16",
                                   "model.action_embedding=8",
                                   "model.hidden=24",
                                   "train.batch_size=4",
                                   "train.max_episode_len=6",
                                   "tokenizer.min_count=1"};
  sets.insert(sets.end(), extra.begin(), extra.end());
  return recipe::parse_recipe(nlohmann::json::object(), "device test recipe", sets);
}

std::string joined(const std::vector<std::string>& lines) {
  std::string out;
  for (const auto& line : lines) out += line + "\n";
  return out;
}

// Two training steps (losses checked), then a decode; the agent's state checked after each.
void train_and_decode(const std::vector<std::string>& sets, torch::Device device) {
  SCOPED_TRACE(joined(sets) + "device " + device.str());
  agents::Workspace ws(make_recipe(sets));
  auto agent = agents::make_agent(ws, device);
  EXPECT_EQ(joined(train::agent_tensors_off_device(*agent, device)), "");
  std::vector<const data::Episode*> batch;
  const int episodes = 4 * agent->batches_per_step();
  for (int i = 0; i < episodes; ++i)
    batch.push_back(&ws.train_episodes[static_cast<std::size_t>(i)]);
  agent->set_training(true);
  for (int step = 0; step < 2; ++step) {
    auto losses = agent->train_step(batch, /*diagnose=*/true);
    EXPECT_EQ(joined(train::losses_off_device(losses, device)), "");
    for (const auto& named : agent->optimizers()) named.optimizer->zero_grad();
    losses.total.backward();
    for (const auto& named : agent->optimizers()) named.optimizer->step();
    EXPECT_EQ(joined(train::agent_tensors_off_device(*agent, device)), "");
  }
  agent->set_training(false);
  std::vector<const data::Episode*> few(batch.begin(), batch.begin() + 4);
  if (agent->produces() == agents::Produces::kInstructions)
    EXPECT_EQ(agent->describe(few, {}).size(), 4u);
  else
    EXPECT_EQ(agent->decode(few, {}).size(), 4u);
  EXPECT_EQ(joined(train::agent_tensors_off_device(*agent, device)), "");
}

std::vector<torch::Device> devices() {
  std::vector<torch::Device> out = {torch::Device(torch::kCPU)};
  if (torch::cuda::is_available()) out.emplace_back(torch::kCUDA);
  return out;
}

class Device : public ::testing::Test {
 protected:
};

}  // namespace

TEST_F(Device, EveryAgentKindKeepsItsTensorsOnTheRecipeDevice) {
  const std::vector<std::vector<std::string>> configurations = {
      {"agent.kind=seq2seq"},
      {"agent.kind=seq2seq", "train.feedback=sample", "causal.enabled=true"},
      {"agent.kind=follower", "model.hidden=32"},
      {"agent.kind=follower", "model.hidden=32", "causal.enabled=true",
       "causal.attach=attended_view"},
      {"agent.kind=speaker", "model.hidden=32"},
      {"agent.kind=envdrop", "train.optimizer=rmsprop"},
      {"agent.kind=envdrop", "train.optimizer=rmsprop", "train.feedback=sample"}};
  for (const auto& device : devices())
    for (const auto& sets : configurations) train_and_decode(sets, device);
}

// The check itself: a module moved off the device, or a loss made elsewhere, is reported.
TEST_F(Device, TheCheckReportsATensorOffTheDevice) {
  agents::StepLosses losses;
  losses.total = torch::zeros({});
  losses.terms.emplace_back("il", torch::Tensor());
  const auto off = train::losses_off_device(losses, torch::Device(torch::kCUDA));
  ASSERT_EQ(off.size(), 2u);
  EXPECT_EQ(off[0], "total: cpu");
  EXPECT_EQ(off[1], "term il: undefined");
}

TEST_F(Device, CudaWithoutACudaLibTorchIsADataErrorNamingTrainDevice) {
  if (torch::cuda::is_available()) GTEST_SKIP() << "this LibTorch has CUDA";
  try {
    train::parse_device(make_recipe({"train.device=\"cuda\""}));
    FAIL() << "cuda accepted";
  } catch (const DataError& e) {
    EXPECT_EQ(e.field(), "train.device");
    EXPECT_NE(std::string(e.what()).find("no usable CUDA"), std::string::npos) << e.what();
  }
}
