// Where an agent's tensors live: what "every tensor on train.device" means, checked. Used by
// the device test on every agent kind; cheap enough to call after any step.
#pragma once

#include <torch/torch.h>

#include <string>
#include <vector>

#include "vln/agents/agent.hpp"

namespace vln::train {

/// "<what>: <device>" for every tensor of the agent's modules (parameters, their gradients,
/// buffers) and optimisers (Adam, RMSprop, SGD state) that is defined and not on `device`.
std::vector<std::string> agent_tensors_off_device(agents::Agent& agent, torch::Device device);

/// The same for a training step's total and terms (undefined ones are reported too: the
/// trainer needs them all).
std::vector<std::string> losses_off_device(const agents::StepLosses& losses, torch::Device device);

}  // namespace vln::train
