// Speaker-Follower's follower networks (Fried et al. 2018; reference digest 5.2):
//  - the encoder is Seq2Seq's EncoderLSTM (learned word embedding with dropout, reversed
//    instruction + EOS, h0 = tanh(Linear(h_last)), c0 = c_last, context dropout);
//  - decoder step t: f~_t = VisualSoftDotAttention(h_{t-1}, 36 panorama rows); LSTMCell over
//    dropout([u_{t-1} ; f~_t]); dropout(h_t) -> Luong attention over the instruction -> h~_t;
//    EltwiseProdScoring(h~_t, candidate embeddings) -> logits, -inf on padded candidates.
#pragma once

#include <torch/torch.h>

#include <utility>

#include "vln/models/seq2seq.hpp"

namespace vln::models {

struct FollowerConfig {
  int vocab_size = 0;        ///< tokenizer ids incl. specials (required)
  int word_embedding = 256;  ///< SF: GloVe 300 (frozen); here learned
  int hidden = 512;          ///< LSTM hidden size, SF 512
  int embedding_dim = 2176;  ///< panorama and candidate rows: view feature D + 128 loc values
  int attention_dim = 256;   ///< dot dimension of the visual attention and the scoring, SF 256
  double dropout = 0.5;      ///< SF 0.5
  /// 0: the visual attention reads the panorama rows (SF); N > 0 (follower only): it reads a
  /// learned projection LayerNorm(ReLU(W r)) of size N of each row, so f~_t is learned.
  int visual_projection = 0;
  /// The size of f~_t: visual_projection if on, else embedding_dim.
  int attended_dim() const { return visual_projection > 0 ? visual_projection : embedding_dim; }
  /// Throws vln::DataError("recipe", "", "<recipe key>", ...) on bad values.
  void validate() const;
};

/// SF VisualSoftDotAttention: the query and every row projected to attention_dim (with
/// biases), softmax over the rows, weighted sum of the raw rows.
class VisualSoftDotAttentionImpl : public torch::nn::Module {
 public:
  VisualSoftDotAttentionImpl(int query_dim, int row_dim, int attention_dim);
  /// h [B, Q], rows [B, N, R] -> (attended [B, R], weights [B, N])
  std::pair<torch::Tensor, torch::Tensor> forward(const torch::Tensor& h,
                                                  const torch::Tensor& rows);

 private:
  torch::nn::Linear query_{nullptr}, key_{nullptr};
};
TORCH_MODULE(VisualSoftDotAttention);

/// SF EltwiseProdScoring: logit_k = w . ((W_h h + b_h) * (W_a u_k + b_a)) + b.
class EltwiseProdScoringImpl : public torch::nn::Module {
 public:
  EltwiseProdScoringImpl(int hidden, int action_dim, int dot_dim);
  /// h [B, H], actions [B, K, A] -> logits [B, K]
  torch::Tensor forward(const torch::Tensor& h, const torch::Tensor& actions);

 private:
  torch::nn::Linear hidden_in_{nullptr}, action_in_{nullptr}, out_{nullptr};
};
TORCH_MODULE(EltwiseProdScoring);

struct FollowerStep {
  torch::Tensor h, c;              ///< [B, hidden] new LSTM state (before dropout)
  torch::Tensor h_tilde;           ///< [B, hidden] attended text context
  torch::Tensor visual_attention;  ///< [B, 36] weights over the panorama
  torch::Tensor attended;  ///< [B, attended_dim] f~_t, the attended panorama feature the LSTM reads
  torch::Tensor logits;    ///< [B, K], -inf where the candidate is padding
};

class FollowerDecoderImpl : public torch::nn::Module {
 public:
  explicit FollowerDecoderImpl(const FollowerConfig& config);
  /// prev_action u_{t-1} [B, E] (zeros at t = 0); panorama [B, 36, E]; actions [B, K, E];
  /// action_padding [B, K] bool (true = no such candidate); h, c [B, hidden].
  FollowerStep forward(const torch::Tensor& prev_action, const torch::Tensor& panorama,
                       const torch::Tensor& actions, const torch::Tensor& action_padding,
                       const torch::Tensor& h, const torch::Tensor& c,
                       const EncoderOutput& encoded);

 private:
  VisualSoftDotAttention visual_attention_{nullptr};
  torch::nn::Dropout dropout_{nullptr};
  torch::nn::LSTMCell lstm_{nullptr};
  SoftDotAttention text_attention_{nullptr};
  EltwiseProdScoring scoring_{nullptr};
  // Registered last, so parameters are unchanged when off.
  LearnedProjection projection_;
};
TORCH_MODULE(FollowerDecoder);

/// Encoder + decoder, registered as "encoder" and "decoder".
class FollowerModelImpl : public torch::nn::Module {
 public:
  explicit FollowerModelImpl(const FollowerConfig& config);
  const FollowerConfig& config() const { return config_; }
  EncoderLSTM encoder{nullptr};
  FollowerDecoder decoder{nullptr};

 private:
  FollowerConfig config_;
};
TORCH_MODULE(FollowerModel);

}  // namespace vln::models
