#include "vln/models/lstm_sequence.hpp"

#include <vector>

#include "vln/core/error.hpp"

namespace vln::models {

LstmSequence run_lstm(torch::nn::LSTMCell& cell, const torch::Tensor& inputs,
                      const torch::Tensor& h0, const torch::Tensor& c0,
                      const torch::Tensor& active) {
  VLN_CHECK(inputs.dim() == 3 && h0.dim() == 2 && h0.sizes() == c0.sizes() &&
                (!active.defined() || active.sizes() == inputs.sizes().slice(0, 2)),
            "inputs " << inputs.sizes() << " h0 " << h0.sizes() << " c0 " << c0.sizes());
  const auto steps = inputs.size(1);
  VLN_CHECK(steps > 0, "an empty sequence");
  auto bias = cell->bias_ih + cell->bias_hh;
  auto projected = torch::addmm(bias, inputs.reshape({-1, inputs.size(2)}), cell->weight_ih.t())
                       .view({inputs.size(0), steps, -1})
                       .unbind(1);  // L x [B, 4H]; unbind: select()'s backward is quadratic
  auto recurrent = cell->weight_hh.t();
  auto h = h0, c = c0;
  std::vector<torch::Tensor> outputs;
  outputs.reserve(static_cast<std::size_t>(steps));
  for (std::int64_t t = 0; t < steps; ++t) {
    auto gates = torch::addmm(projected[t], h, recurrent).chunk(4, 1);
    auto c_next = torch::sigmoid(gates[1]) * c + torch::sigmoid(gates[0]) * torch::tanh(gates[2]);
    auto h_next = torch::sigmoid(gates[3]) * torch::tanh(c_next);
    if (active.defined()) {
      auto on = active.select(1, t).unsqueeze(1);  // [B, 1]
      h = torch::where(on, h_next, h);
      c = torch::where(on, c_next, c);
      outputs.push_back(h_next * on.to(h_next.dtype()));
    } else {
      h = h_next;
      c = c_next;
      outputs.push_back(h_next);
    }
  }
  return {torch::stack(outputs, 1), h, c};
}

}  // namespace vln::models
