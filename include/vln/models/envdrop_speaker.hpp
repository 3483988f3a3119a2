// EnvDrop's speaker networks (Tan, Yu, Bansal 2019; reference digest 6.4):
//  - encoder: the route's candidate rows (the feature of the move taken at each step, a zero
//    row for the final STOP step) with feature dropout on the visual columns -> bidirectional
//    LSTM (hidden/2 per direction) -> dropout; per step, attention with that state as query over
//    the step's 36 view rows (also feature-dropped), h~ = tanh(W[attended ; h]) -> dropout ->
//    a second bidirectional LSTM -> dropout = the context. Each direction stops at the route's
//    length, as a packed LSTM would.
//  - decoder: word embedding (padding 0) -> dropout -> LSTM from a zero state -> dropout ->
//    attention over the context (masked past the route's end) -> dropout -> Linear to the
//    vocabulary.
// Back-translation passes an environmental-dropout mask instead: it multiplies the visual
// columns and replaces the feature dropout (digest 6.5).
#pragma once

#include <torch/torch.h>

#include "vln/models/seq2seq.hpp"

namespace vln::models {

struct EnvDropSpeakerConfig {
  int vocab_size = 0;        ///< tokenizer ids incl. specials (required)
  int word_embedding = 256;  ///< EnvDrop wemb 256
  int hidden = 512;          ///< rnnDim 512 (the encoder's LSTMs: hidden/2 per direction; even)
  int angle_dim = 128;       ///< angleFeatSize 128 (the last columns of every row)
  int feature_dim = 2048;    ///< the visual columns of a row (0 = no-vision mode)
  double dropout = 0.6;      ///< speaker.bash 0.6
  double feature_dropout = 0.3;
  int row_dim() const { return feature_dim + angle_dim; }
  /// Throws vln::DataError("recipe", "", "<recipe key>", ...) on bad values.
  void validate() const;
};

/// One batch of routes, T = the longest route (moves + the STOP step).
struct SpeakerRoute {
  torch::Tensor candidates;  ///< [B, T, R] the row of the move taken at each step (0: STOP, pad)
  torch::Tensor views;       ///< [B, T, 36, R] the view rows at each step
  torch::Tensor lengths;     ///< [B] int64 (CPU) steps of each route (>= 1)
};

struct EnvDropSpeakerEncoding {
  torch::Tensor context;   ///< [B, T, hidden]
  torch::Tensor pad_mask;  ///< [B, T] bool, true past a route's end
  torch::Tensor attended;  ///< [B, T, R] the attended view rows (the module's f~_t)
};

/// EnvDrop's SoftDotAttention(query_dim, row_dim): scores = rows . (W_in q), weighted sum of the
/// rows, h~ = tanh(W_out[weighted ; q]) of size query_dim; no biases.
class ViewContextAttentionImpl : public torch::nn::Module {
 public:
  ViewContextAttentionImpl(int query_dim, int row_dim);
  /// queries [N, Q], rows [N, V, R] -> (h~ [N, Q], weighted rows [N, R])
  std::pair<torch::Tensor, torch::Tensor> forward(const torch::Tensor& queries,
                                                  const torch::Tensor& rows);

 private:
  torch::nn::Linear linear_in_{nullptr}, linear_out_{nullptr};
};
TORCH_MODULE(ViewContextAttention);

class EnvDropSpeakerEncoderImpl : public torch::nn::Module {
 public:
  explicit EnvDropSpeakerEncoderImpl(const EnvDropSpeakerConfig& config);
  /// visual_mask undefined: feature dropout on the visual columns; else it multiplies them
  /// (broadcastable to [B, T, feature_dim]; the same factor for every view of a step) and no
  /// feature dropout is drawn.
  EnvDropSpeakerEncoding forward(const SpeakerRoute& route, const torch::Tensor& visual_mask = {});

 private:
  torch::Tensor drop_visual(const torch::Tensor& rows, const torch::Tensor& visual_mask,
                            bool views);
  /// Both directions over x [B, T, D], each stopped at lengths ([B] on x's device).
  torch::Tensor bidirectional(torch::nn::LSTM& forward_lstm, torch::nn::LSTM& backward_lstm,
                              const torch::Tensor& x, const torch::Tensor& lengths);

  int feature_dim_;
  torch::nn::Dropout dropout_{nullptr}, feature_dropout_{nullptr};
  torch::nn::LSTM lstm_forward_{nullptr}, lstm_backward_{nullptr};
  ViewContextAttention view_attention_{nullptr};
  torch::nn::LSTM post_forward_{nullptr}, post_backward_{nullptr};
};
TORCH_MODULE(EnvDropSpeakerEncoder);

struct EnvDropSpeakerStep {
  torch::Tensor logits;  ///< [B, L, vocab]
  torch::Tensor h, c;    ///< [1, B, hidden] the LSTM state after the last word
};

class EnvDropSpeakerDecoderImpl : public torch::nn::Module {
 public:
  explicit EnvDropSpeakerDecoderImpl(const EnvDropSpeakerConfig& config);
  /// words [B, L] int64 read in order from (h, c) ([1, B, hidden]; undefined = zeros).
  /// `running` [B, L] bool (undefined: all): the positions whose logits matter (a prefix of each
  /// row, as teacher forcing's non-PAD targets); the LSTM stops each row after its last one, as
  /// a packed LSTM, and those logits are unchanged (h, c are then each row's at its end).
  EnvDropSpeakerStep forward(const torch::Tensor& words, const EnvDropSpeakerEncoding& encoded,
                             const torch::Tensor& h = {}, const torch::Tensor& c = {},
                             const torch::Tensor& running = {});

 private:
  int hidden_;
  torch::nn::Embedding embedding_{nullptr};
  torch::nn::Dropout dropout_{nullptr};
  torch::nn::LSTM lstm_{nullptr};
  SoftDotAttention attention_{nullptr};
  torch::nn::Linear projection_{nullptr};
};
TORCH_MODULE(EnvDropSpeakerDecoder);

/// Encoder + decoder, registered as "encoder" and "decoder".
class EnvDropSpeakerModelImpl : public torch::nn::Module {
 public:
  explicit EnvDropSpeakerModelImpl(const EnvDropSpeakerConfig& config);
  const EnvDropSpeakerConfig& config() const { return config_; }
  EnvDropSpeakerEncoder encoder{nullptr};
  EnvDropSpeakerDecoder decoder{nullptr};

 private:
  EnvDropSpeakerConfig config_;
};
TORCH_MODULE(EnvDropSpeakerModel);

}  // namespace vln::models
