// EnvDrop's listener networks (Tan, Yu, Bansal 2019; reference digest 6.2):
//  - encoder: word embedding (padding 0) -> dropout -> bidirectional LSTM, hidden/2 per
//    direction, each sequence stopped at its length as with packing; the decoder's first
//    h~_0 = tanh(Linear(max over time of the context)) (`subout` max; padded zeros take part)
//    or tanh(Linear([h_bwd ; h_fwd])) (`subout` tanh); c_0 = [c_bwd ; c_fwd]; context dropout.
//  - decoder step: a~ = dropout(tanh(Linear(angle input 128 -> action_embedding))); feature
//    dropout on the visual part only of the view and candidate rows; f~_t = attention with query
//    dropout(h~_{t-1}) over the 36 view rows (the weighted sum, no output layer); h_t, c_t =
//    LSTMCell([a~ ; f~_t]) from (h~_{t-1}, c_{t-1}); h~_t = tanh(W[attn(dropout(h_t)) ;
//    dropout(h_t)]) over the instruction; logit_k = g_k . (W_G dropout(h~_t)), -inf on padding.
//  - critic: Linear(hidden, hidden) -> ReLU -> dropout -> Linear(hidden, 1) on h_t.
#pragma once

#include <torch/torch.h>

#include <string>

#include "vln/models/seq2seq.hpp"

namespace vln::models {

struct EnvDropConfig {
  int vocab_size = 0;         ///< tokenizer ids incl. specials (required)
  int word_embedding = 256;   ///< EnvDrop wemb 256
  int hidden = 512;           ///< rnnDim 512: the decoder's LSTM; the encoder has hidden/2 per
                              ///< direction (must be even)
  int action_embedding = 64;  ///< aemb 64
  int angle_dim = 128;        ///< angleFeatSize 128 (the last columns of every row)
  int feature_dim = 2048;     ///< the visual columns of a row (0 = no-vision mode)
  double dropout = 0.5;
  double feature_dropout = 0.3;  ///< featdropout 0.3
  std::string subout = "max";    ///< "max" | "tanh"
  /// > 0: the learned projection variant: the decoder reads every view and candidate row as
  /// LayerNorm(ReLU(W row)) of this size (after feature dropout) instead of the row itself.
  int visual_projection = 0;
  int row_dim() const { return feature_dim + angle_dim; }
  /// The size of the rows the decoder attends over and scores: visual_projection or row_dim.
  int read_dim() const { return visual_projection > 0 ? visual_projection : row_dim(); }
  /// Throws vln::DataError("recipe", "", "<recipe key>", ...) on bad values.
  void validate() const;
};

/// Bidirectional instruction encoder; EncoderOutput.context is [B, L, hidden] = [fwd ; bwd].
class EnvDropEncoderImpl : public torch::nn::Module {
 public:
  explicit EnvDropEncoderImpl(const EnvDropConfig& config);
  /// tokens [B, L] int64 padded with 0; lengths [B] int64 (>= 1).
  EncoderOutput forward(const torch::Tensor& tokens, const torch::Tensor& lengths);

 private:
  /// One direction over the padded batch: outputs [B, L, H] (0 at padding) and the final state.
  struct Direction {
    torch::Tensor outputs, h, c;
  };
  Direction run(torch::nn::LSTMCell& cell, const torch::Tensor& embeds,
                const torch::Tensor& lengths, bool backward);

  int direction_hidden_;
  bool max_subout_;
  torch::nn::Embedding embedding_{nullptr};
  torch::nn::Dropout dropout_{nullptr};
  torch::nn::LSTMCell forward_lstm_{nullptr}, backward_lstm_{nullptr};
  torch::nn::Linear encoder2decoder_{nullptr};
};
TORCH_MODULE(EnvDropEncoder);

/// EnvDrop's SoftDotAttention without the output layer: scores = rows . (W query), softmax.
class RowAttentionImpl : public torch::nn::Module {
 public:
  RowAttentionImpl(int query_dim, int row_dim);
  /// query [B, Q], rows [B, N, R] -> (weighted sum [B, R], scores [B, N] before the softmax:
  /// the candidate logits when the rows are candidates)
  std::pair<torch::Tensor, torch::Tensor> forward(const torch::Tensor& query,
                                                  const torch::Tensor& rows);
  /// forward().first alone, through dot_attention (one pass over the rows each way).
  torch::Tensor attend(const torch::Tensor& query, const torch::Tensor& rows);

 private:
  torch::nn::Linear linear_in_{nullptr};
};
TORCH_MODULE(RowAttention);

/// What one decoder step returns; everything a rollout, the critic and the causal module need.
struct EnvDropStep {
  torch::Tensor h, c;              ///< [B, hidden] the LSTM output (the critic's input) and cell
  torch::Tensor h_tilde;           ///< [B, hidden] the next recurrent h~_t
  torch::Tensor logits;            ///< [B, K], -inf where the candidate is padding
  torch::Tensor attended;          ///< [B, R] f~_t (from the feature-dropped views)
  torch::Tensor action_embedding;  ///< [B, action_embedding] a~ (after dropout), the LSTM input
  torch::Tensor candidates;        ///< [B, K, R] the candidate rows as scored (feature-dropped)
};

class EnvDropDecoderImpl : public torch::nn::Module {
 public:
  explicit EnvDropDecoderImpl(const EnvDropConfig& config);
  /// angle_input [B, angle_dim] (angle feature of the agent's heading and elevation); views
  /// [B, 36, R]; candidates [B, K, R] (STOP's zero row included); candidate_padding [B, K]
  /// bool (true = no such candidate); h_tilde, c [B, hidden] the recurrent state. In training,
  /// views' and candidates' visual columns are dropped out in place when they need no gradient
  /// (the per-step tensors an environment builds; the same mask and values as a copy would get).
  EnvDropStep forward(const torch::Tensor& angle_input, const torch::Tensor& views,
                      const torch::Tensor& candidates, const torch::Tensor& candidate_padding,
                      const torch::Tensor& h_tilde, const torch::Tensor& c,
                      const EncoderOutput& encoded);

 private:
  /// Feature dropout on the visual columns only; the angle columns pass unchanged; then the
  /// projection when the config has one.
  torch::Tensor read_rows(const torch::Tensor& rows);

  int feature_dim_;
  LearnedProjection projection_;
  torch::nn::Linear action_in_{nullptr};
  torch::nn::Dropout dropout_{nullptr}, feature_dropout_{nullptr};
  RowAttention view_attention_{nullptr};
  torch::nn::LSTMCell lstm_{nullptr};
  SoftDotAttention text_attention_{nullptr};
  RowAttention candidate_scoring_{nullptr};  ///< bilinear g_k . (W_G h~), unnormalised
};
TORCH_MODULE(EnvDropDecoder);

class EnvDropCriticImpl : public torch::nn::Module {
 public:
  EnvDropCriticImpl(int hidden, double dropout);
  /// h [B, hidden] -> V [B]
  torch::Tensor forward(const torch::Tensor& h);

 private:
  torch::nn::Linear in_{nullptr}, out_{nullptr};  // "hidden_layer", "value_layer" ("in" is a
                                                  // TorchScript keyword: archives would not load)
  torch::nn::Dropout dropout_{nullptr};
};
TORCH_MODULE(EnvDropCritic);

/// Encoder + decoder + critic, registered as "encoder", "decoder", "critic".
class EnvDropListenerImpl : public torch::nn::Module {
 public:
  explicit EnvDropListenerImpl(const EnvDropConfig& config);
  const EnvDropConfig& config() const { return config_; }
  EnvDropEncoder encoder{nullptr};
  EnvDropDecoder decoder{nullptr};
  EnvDropCritic critic{nullptr};

 private:
  EnvDropConfig config_;
};
TORCH_MODULE(EnvDropListener);

}  // namespace vln::models
