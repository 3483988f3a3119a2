// Speaker-Follower's speaker networks (Fried et al. 2018; reference digest 5.3):
//  - the encoder runs along a route: at step t, f~_t = VisualSoftDotAttention(h_{t-1}, the 36
//    panorama rows), then LSTMCell(dropout([u_t ; f~_t])) where u_t is the embedding of the action
//    taken at t (the zero STOP row at the route's end); the context is the stack of dropout(h_t);
//    the decoder starts from (tanh(Linear(h_last)), c_last);
//  - the decoder: word embedding (learned, dropout) -> LSTMCell -> Luong attention over the
//    route context (masked) -> dropout -> Linear to the vocabulary.
#pragma once

#include <torch/torch.h>

#include "vln/models/speaker_follower.hpp"

namespace vln::models {

/// The speaker has the follower's sizes (word embedding, hidden, row dimension, attention
/// dimension, dropout; SF uses the same for both).
using SpeakerConfig = FollowerConfig;

/// The route as the encoder reads it, T = the longest route of the batch (moves + STOP).
struct RouteInputs {
  torch::Tensor panorama;  ///< [B, T, 36, E] the panorama at each step
  torch::Tensor actions;   ///< [B, T, E] the action taken at each step (zero row: STOP / padding)
  torch::Tensor mask;      ///< [B, T] bool, true where the step exists
};

struct SpeakerEncoding {
  torch::Tensor context;   ///< [B, T, hidden] dropout(h_t) per step
  torch::Tensor pad_mask;  ///< [B, T] bool, true past a route's end
  torch::Tensor h0, c0;    ///< [B, hidden] the decoder's initial state
  torch::Tensor attended;  ///< [B, T, E] f~_t per step (for the Causal Understanding Module)
};

class SpeakerEncoderImpl : public torch::nn::Module {
 public:
  explicit SpeakerEncoderImpl(const SpeakerConfig& config);
  SpeakerEncoding forward(const RouteInputs& route);

 private:
  int hidden_;
  VisualSoftDotAttention visual_attention_{nullptr};
  torch::nn::Dropout dropout_{nullptr};
  torch::nn::LSTMCell lstm_{nullptr};
  torch::nn::Linear encoder2decoder_{nullptr};
};
TORCH_MODULE(SpeakerEncoder);

struct SpeakerStep {
  torch::Tensor h, c;    ///< [B, hidden] the new LSTM state
  torch::Tensor logits;  ///< [B, vocab]
};

class SpeakerDecoderImpl : public torch::nn::Module {
 public:
  explicit SpeakerDecoderImpl(const SpeakerConfig& config);
  /// One word: previous word ids [B] int64, state (h, c) -> logits over the next word.
  SpeakerStep forward(const torch::Tensor& words, const torch::Tensor& h, const torch::Tensor& c,
                      const SpeakerEncoding& encoded);
  /// forward() over a whole known word sequence from (encoded.h0, encoded.c0), as teacher
  /// forcing reads it: words [B, L] int64 (the word read at each step) -> logits
  /// [B, L, vocab]. Equal to stepping forward() (in eval mode; dropout masks are drawn per
  /// sequence rather than per step), several times faster. `running` [B, L] bool (undefined: all):
  /// the positions whose logits matter (a prefix of each row); the LSTM stops each row after its
  /// last one, as a packed LSTM, and those logits are unchanged.
  torch::Tensor teacher_forced(const torch::Tensor& words, const SpeakerEncoding& encoded,
                               const torch::Tensor& running = {});
  /// As EncoderLSTM::use_word_vectors (freeze: no training, no embedding dropout).
  void use_word_vectors(const torch::Tensor& vectors, const torch::Tensor& found, bool freeze);

 private:
  bool embedding_dropout_ = true;
  torch::nn::Embedding embedding_{nullptr};
  torch::nn::Dropout dropout_{nullptr};
  torch::nn::LSTMCell lstm_{nullptr};
  SoftDotAttention attention_{nullptr};
  torch::nn::Linear projection_{nullptr};
};
TORCH_MODULE(SpeakerDecoder);

/// Encoder + decoder, registered as "encoder" and "decoder".
class SpeakerModelImpl : public torch::nn::Module {
 public:
  explicit SpeakerModelImpl(const SpeakerConfig& config);
  const SpeakerConfig& config() const { return config_; }
  /// Teacher-forced log-probabilities of `targets` [B, L] (words + EOS, PAD = 0 after the end)
  /// given the route: [B, L] log P(target_l | route, target_<l), 0 where the target is PAD.
  /// The decoder reads BOS first (bos_id).
  torch::Tensor target_log_probs(const SpeakerEncoding& encoded, const torch::Tensor& targets,
                                 std::int64_t bos_id);
  SpeakerEncoder encoder{nullptr};
  SpeakerDecoder decoder{nullptr};

 private:
  SpeakerConfig config_;
};
TORCH_MODULE(SpeakerModel);

}  // namespace vln::models
