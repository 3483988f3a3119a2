// An LSTMCell run over a whole input sequence, faster than stepping the module.
//
// The input projection W_ih x_t + b_ih + b_hh of every step is one GEMM over [B*L, I] (and its
// weight gradient one GEMM in the backward pass) instead of L small ones; only the recurrent
// product h_{t-1} W_hh^T stays inside the loop. The whole sequence is one autograd node: the
// forward pass records nothing, the backward pass is back-propagation through time written out
// (per step one elementwise pass and one GEMM), so a step costs a handful of operator calls
// instead of some thirty recorded ones and their backward nodes. On the CPU the elementwise
// parts are plain loops; elsewhere ATen ops. The cell is LSTMCell's (gate order i, f, g, o)
// with the module's own parameters, so checkpoints and results keep their meaning; values agree
// with stepping the module to float rounding.
#pragma once

#include <torch/torch.h>

namespace vln::models {

struct LstmSequence {
  torch::Tensor outputs;  ///< [B, L, H] h_t of every step (0 where `active` is false)
  torch::Tensor h, c;     ///< [B, H] the state after the last active step of each row
};

/// One LSTM layer's parameters (LSTMCell's, or a one-layer unidirectional LSTM's *_l0).
struct LstmWeights {
  torch::Tensor w_ih, w_hh, b_ih, b_hh;  ///< [4H, I], [4H, H], [4H], [4H]; gates i, f, g, o
};
LstmWeights lstm_weights(torch::nn::LSTMCell& cell);
/// A one-layer unidirectional LSTM's; another layout -> InternalError.
LstmWeights lstm_weights(torch::nn::LSTM& lstm);

/// `inputs` [B, L, I]; `h0`, `c0` [B, H]; `active` [B, L] bool or undefined (all active): a row
/// whose step is inactive keeps its state (a sequence frozen after its end, as packing gives).
LstmSequence run_lstm(const LstmWeights& weights, const torch::Tensor& inputs,
                      const torch::Tensor& h0, const torch::Tensor& c0,
                      const torch::Tensor& active = {});
LstmSequence run_lstm(torch::nn::LSTMCell& cell, const torch::Tensor& inputs,
                      const torch::Tensor& h0, const torch::Tensor& c0,
                      const torch::Tensor& active = {});

/// true: the elementwise parts as ATen ops on the CPU too (what other devices run), so tests
/// can compare both kernels; false (the default): plain loops on the CPU. Not thread-safe.
void use_portable_lstm_kernels(bool on);

}  // namespace vln::models
