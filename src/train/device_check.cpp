#include "vln/train/device_check.hpp"

#include <sstream>

namespace vln::train {
namespace {

void check(const torch::Tensor& t, torch::Device device, const std::string& what,
           std::vector<std::string>& off) {
  if (!t.defined() || t.device() == device) return;
  std::ostringstream line;
  line << what << ": " << t.device();
  off.push_back(line.str());
}

void check_optimizer_state(torch::optim::OptimizerParamState& state, torch::Device device,
                           const std::string& what, std::vector<std::string>& off) {
  if (auto* adam = dynamic_cast<torch::optim::AdamParamState*>(&state)) {
    check(adam->exp_avg(), device, what + ".exp_avg", off);
    check(adam->exp_avg_sq(), device, what + ".exp_avg_sq", off);
    check(adam->max_exp_avg_sq(), device, what + ".max_exp_avg_sq", off);
  } else if (auto* rms = dynamic_cast<torch::optim::RMSpropParamState*>(&state)) {
    check(rms->square_avg(), device, what + ".square_avg", off);
    check(rms->momentum_buffer(), device, what + ".momentum_buffer", off);
    check(rms->grad_avg(), device, what + ".grad_avg", off);
  } else if (auto* sgd = dynamic_cast<torch::optim::SGDParamState*>(&state)) {
    check(sgd->momentum_buffer(), device, what + ".momentum_buffer", off);
  } else {
    off.push_back(what + ": an optimiser state this check does not know");
  }
}

}  // namespace

std::vector<std::string> agent_tensors_off_device(agents::Agent& agent, torch::Device device) {
  std::vector<std::string> off;
  for (const auto& named : agent.modules()) {
    for (const auto& p : named.module->named_parameters()) {
      check(p.value(), device, named.name + "." + p.key(), off);
      check(p.value().grad(), device, named.name + "." + p.key() + ".grad", off);
    }
    for (const auto& b : named.module->named_buffers())
      check(b.value(), device, named.name + "." + b.key(), off);
  }
  for (const auto& named : agent.optimizers()) {
    auto& state = named.optimizer->state();
    std::size_t index = 0;
    for (auto& group : named.optimizer->param_groups())
      for (auto& param : group.params()) {
        auto it = state.find(c10::guts::to_string(param.unsafeGetTensorImpl()));
        const std::string what = named.name + ".state[" + std::to_string(index++) + "]";
        if (it != state.end()) check_optimizer_state(*it->second, device, what, off);
      }
  }
  return off;
}

std::vector<std::string> losses_off_device(const agents::StepLosses& losses, torch::Device device) {
  std::vector<std::string> off;
  if (!losses.total.defined()) off.push_back("total: undefined");
  check(losses.total, device, "total", off);
  for (const auto& [name, value] : losses.terms) {
    if (!value.defined()) off.push_back("term " + name + ": undefined");
    check(value, device, "term " + name, off);
  }
  return off;
}

}  // namespace vln::train
