#include "vln/train/distributed.hpp"

#include <cstdlib>
#include <limits>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

#include "vln/core/error.hpp"

namespace vln::train {
namespace {

std::optional<std::string> env(const char* name) {
  const char* value = std::getenv(name);
  if (value == nullptr || *value == '\0') return std::nullopt;
  return std::string(value);
}

// The integer in environment variable `name` within [low, high], or `fallback` when unset.
long env_integer(const char* name, long fallback, long low, long high) {
  const auto text = env(name);
  if (!text) return fallback;
  char* end = nullptr;
  const long value = std::strtol(text->c_str(), &end, 10);
  if (end == text->c_str() || *end != '\0' || value < low || value > high)
    throw DataError("environment", "", name,
                    "expected an integer in [" + std::to_string(low) + ", " + std::to_string(high) +
                        "], got \"" + *text + "\"");
  return value;
}

// Loopback rendezvous binds Gloo to 127.0.0.1; GLOO_SOCKET_IFNAME picks an interface (as in
// PyTorch); otherwise the address this host's name resolves to.
std::shared_ptr<::gloo::transport::Device> gloo_device(const DistributedConfig& config) {
  if (auto interface = env("GLOO_SOCKET_IFNAME"))
    return c10d::ProcessGroupGloo::createDeviceForInterface(*interface);
  if (config.master_addr == "127.0.0.1" || config.master_addr == "localhost")
    return c10d::ProcessGroupGloo::createDeviceForHostname("127.0.0.1");
  return c10d::ProcessGroupGloo::createDefaultDevice();
}

std::string failure(const DistributedConfig& config, const std::string& what,
                    const std::exception& e) {
  std::string message = e.what();
  if (auto c10 = dynamic_cast<const c10::Error*>(&e)) message = c10->what_without_backtrace();
  return "rank " + std::to_string(config.rank) + " of " + std::to_string(config.world_size) + ": " +
         what + " failed (another rank exited or the network to " + config.master_addr + ":" +
         std::to_string(config.master_port) + " failed; timeout " +
         std::to_string(config.timeout.count()) + " s): " + message;
}

}  // namespace

std::optional<DistributedConfig> distributed_from_environment() {
  constexpr long kMaxRanks = 1 << 16;
  DistributedConfig config;
  config.world_size = static_cast<int>(env_integer("WORLD_SIZE", 1, 1, kMaxRanks));
  if (config.world_size == 1) return std::nullopt;
  if (!env("RANK")) throw DataError("environment", "", "RANK", "required when WORLD_SIZE is set");
  config.rank = static_cast<int>(env_integer("RANK", 0, 0, config.world_size - 1));
  config.master_addr = env("MASTER_ADDR").value_or("127.0.0.1");
  config.master_port = static_cast<int>(env_integer("MASTER_PORT", 29500, 1, 65535));
  config.timeout = std::chrono::seconds(
      env_integer("VLN_DIST_TIMEOUT", 1800, 1, std::numeric_limits<int>::max()));
  return config;
}

struct ProcessGroup::Impl {
  c10::intrusive_ptr<c10d::TCPStore> store;
  c10::intrusive_ptr<c10d::ProcessGroupGloo> group;
};

ProcessGroup::ProcessGroup(const DistributedConfig& config)
    : config_(config), impl_(std::make_unique<Impl>()) {
  try {
    c10d::TCPStoreOptions options;
    options.port = static_cast<std::uint16_t>(config.master_port);
    options.isServer = config.rank == 0;
    options.numWorkers = static_cast<std::size_t>(config.world_size);
    options.timeout = config.timeout;
    impl_->store = c10::make_intrusive<c10d::TCPStore>(config.master_addr, options);
    auto gloo = c10d::ProcessGroupGloo::Options::create(config.timeout);
    gloo->devices.push_back(gloo_device(config));
    impl_->group = c10::make_intrusive<c10d::ProcessGroupGloo>(impl_->store, config.rank,
                                                               config.world_size, gloo);
  } catch (const std::exception& e) {
    throw DistributedError(failure(config, "the rendezvous", e));
  }
}

ProcessGroup::~ProcessGroup() = default;

void ProcessGroup::all_reduce(const std::vector<torch::Tensor>& tensors, Reduction reduction,
                              const std::string& what) {
  if (tensors.empty()) return;
  std::vector<torch::Tensor> flat_parts;
  for (const auto& t : tensors) flat_parts.push_back(t.detach().to(torch::kCPU).reshape(-1));
  std::vector<torch::Tensor> buffer = {torch::cat(flat_parts)};
  try {
    impl_->group->allreduce(buffer)->wait();
  } catch (const std::exception& e) {
    throw DistributedError(failure(config_, what, e));
  }
  if (reduction == Reduction::kAverage) buffer[0].div_(config_.world_size);
  torch::NoGradGuard no_grad;
  std::int64_t offset = 0;
  for (const auto& t : tensors) {
    const auto n = t.numel();
    t.copy_(buffer[0].narrow(0, offset, n).view(t.sizes()));
    offset += n;
  }
}

void ProcessGroup::broadcast(const std::vector<torch::Tensor>& tensors, const std::string& what) {
  torch::NoGradGuard no_grad;
  for (const auto& t : tensors) {
    std::vector<torch::Tensor> buffer = {t.detach().to(torch::kCPU).contiguous().clone()};
    try {
      impl_->group->broadcast(buffer)->wait();
    } catch (const std::exception& e) {
      throw DistributedError(failure(config_, what, e));
    }
    t.copy_(buffer[0]);
  }
}

void ProcessGroup::barrier(const std::string& what) {
  try {
    impl_->group->barrier()->wait();
  } catch (const std::exception& e) {
    throw DistributedError(failure(config_, what, e));
  }
}

SyncedStep synchronise_step(ProcessGroup& group, const std::vector<torch::Tensor>& parameters,
                            const std::vector<double>& losses, bool stop, Reduction reduction,
                            std::int64_t iteration) {
  std::vector<torch::Tensor> trained;
  for (const auto& p : parameters)
    if (p.requires_grad()) trained.push_back(p);
  const auto n_losses = static_cast<std::int64_t>(losses.size());
  auto header = torch::zeros({n_losses + 1 + static_cast<std::int64_t>(trained.size())},
                             torch::TensorOptions().dtype(torch::kDouble));
  auto h = header.accessor<double, 1>();
  for (std::int64_t i = 0; i < n_losses; ++i) h[i] = losses[static_cast<std::size_t>(i)];
  h[n_losses] = stop ? 1.0 : 0.0;
  for (std::size_t i = 0; i < trained.size(); ++i)
    h[n_losses + 1 + static_cast<std::int64_t>(i)] = trained[i].grad().defined() ? 1.0 : 0.0;
  const std::string step = "iteration " + std::to_string(iteration);
  group.all_reduce({header}, Reduction::kSum, "the loss exchange of " + step);

  SyncedStep out;
  const double scale = reduction == Reduction::kAverage ? 1.0 / group.world_size() : 1.0;
  for (std::int64_t i = 0; i < n_losses; ++i) out.losses.push_back(h[i] * scale);
  out.stop = h[n_losses] > 0;
  std::vector<torch::Tensor> grads;
  for (std::size_t i = 0; i < trained.size(); ++i) {
    if (h[n_losses + 1 + static_cast<std::int64_t>(i)] == 0) continue;  // no rank has one
    auto& p = trained[i];
    if (!p.grad().defined()) p.mutable_grad() = torch::zeros_like(p);
    grads.push_back(p.grad());
  }
  group.all_reduce(grads, reduction, "the gradient all-reduce of " + step);
  return out;
}

std::vector<std::size_t> shard_positions(std::size_t batch_size, int batches_per_step, int rank,
                                         int world_size) {
  const auto ranks = static_cast<std::size_t>(world_size);
  VLN_CHECK(ranks > 0 && batch_size % ranks == 0,
            "batch " << batch_size << " does not split into " << world_size << " shards");
  const std::size_t shard = batch_size / ranks;
  std::vector<std::size_t> positions;
  for (int b = 0; b < batches_per_step; ++b)
    for (std::size_t i = 0; i < shard; ++i)
      positions.push_back(static_cast<std::size_t>(b) * batch_size +
                          static_cast<std::size_t>(rank) * shard + i);
  return positions;
}

}  // namespace vln::train
