// Data-parallel training over torch.distributed's c10d with the Gloo backend (CPU tensors,
// TCP): the torchrun environment, a process group, the all-reduce of gradients and each
// rank's shard of a batch. The trainer uses it when WORLD_SIZE > 1 (vln_train --nproc N sets
// that environment for N ranks on this machine).
#pragma once

#include <torch/torch.h>

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace vln::train {

/// Where this process sits in a data-parallel run (torchrun's conventions).
struct DistributedConfig {
  int rank = 0;
  int world_size = 1;
  std::string master_addr = "127.0.0.1";
  int master_port = 29500;
  /// How long a collective (or the rendezvous) waits for the other ranks before failing.
  std::chrono::seconds timeout{1800};
};

/// A collective failed (a rank exited, the network broke, the timeout passed). vln_train
/// prints it and exits 3.
class DistributedError : public std::runtime_error {
 public:
  explicit DistributedError(const std::string& message) : std::runtime_error(message) {}
};

/// RANK, WORLD_SIZE, MASTER_ADDR (default 127.0.0.1), MASTER_PORT (default 29500) and
/// VLN_DIST_TIMEOUT (seconds, default 1800) from the environment; nullopt when WORLD_SIZE is
/// unset or 1. A malformed value -> DataError naming the variable.
std::optional<DistributedConfig> distributed_from_environment();

/// How the ranks' gradients combine: kAverage for a loss that is a mean over the batch (every
/// agent's: then N ranks x B/N equal 1 x B), kSum for a loss that is a plain sum over it.
enum class Reduction { kAverage, kSum };

/// A Gloo process group over a TCP store served by rank 0 at master_addr:master_port.
/// Constructing it waits (up to the timeout) for every rank.
class ProcessGroup {
 public:
  explicit ProcessGroup(const DistributedConfig& config);
  ~ProcessGroup();
  ProcessGroup(const ProcessGroup&) = delete;
  ProcessGroup& operator=(const ProcessGroup&) = delete;

  int rank() const { return config_.rank; }
  int world_size() const { return config_.world_size; }

  /// All-reduce `tensors` in place (one flat buffer, one collective). `what` names the
  /// operation in the error when a peer fails.
  void all_reduce(const std::vector<torch::Tensor>& tensors, Reduction reduction,
                  const std::string& what);
  /// Overwrite `tensors` with rank 0's values.
  void broadcast(const std::vector<torch::Tensor>& tensors, const std::string& what);
  /// Wait for every rank.
  void barrier(const std::string& what);

 private:
  struct Impl;
  DistributedConfig config_;
  std::unique_ptr<Impl> impl_;
};

/// What the ranks agreed on after one step's backward pass.
struct SyncedStep {
  std::vector<double> losses;  ///< the ranks' loss values combined by the reduction
  bool stop = false;           ///< some rank was asked to stop (a signal)
};

/// After backward on every rank: one collective combines the loss values, the stop requests
/// and which parameters have a gradient (one no rank has stays undefined, as in one process),
/// a second combines the gradients by `reduction`. `iteration` names the step in errors.
SyncedStep synchronise_step(ProcessGroup& group, const std::vector<torch::Tensor>& parameters,
                            const std::vector<double>& losses, bool stop, Reduction reduction,
                            std::int64_t iteration);

/// Positions (into a batch of batches_per_step consecutive batches of batch_size) that `rank`
/// of `world_size` trains on: the rank-th 1/world_size of each of those batches.
std::vector<std::size_t> shard_positions(std::size_t batch_size, int batches_per_step, int rank,
                                         int world_size);

}  // namespace vln::train
