// The R2R Seq2Seq agent's networks (Anderson et al. 2018; reference digest section 4):
//  - EncoderLSTM: word embedding (padding_idx 0) -> dropout -> 1-layer unidirectional LSTM over
//    the (reversed) instruction, each sequence stopped at its length as with packing; decoder init
//    h0 = tanh(Linear(h_last)), c0 = c_last; the context vectors get dropout.
//  - AttnDecoderLSTM: input [E_a(a_{t-1}) ; v_t] -> dropout -> LSTMCell; h_t -> dropout -> Luong
//    "general" attention (SoftDotAttention, no biases, masked softmax) -> h~_t -> Linear(hidden
//    -> 6). v_t = f_t (the reference), or with model.visual_projection > 0 the learned
//    g_t = LayerNorm(ReLU(W f_t)) (`project`).
//  - optionally the Causal Understanding Module at one of the CausalAttachment points.
// The rollout (environment, teacher, feedback modes, losses) lives in vln::train.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <string>

#include "vln/models/causal_module.hpp"

namespace vln::models {

/// The low-level action space. Outputs are the first 6; <start> and <ignore> are inputs only
/// (<ignore> is also the CE ignore_index for agents that already ended).
enum LowLevelAction : std::int64_t {
  kLeft = 0,
  kRight = 1,
  kUp = 2,
  kDown = 3,
  kForward = 4,
  kEnd = 5,
  kStart = 6,
  kIgnore = 7,
};
inline constexpr int kNumActionOutputs = 6;
inline constexpr int kNumActionInputs = 8;
/// "left", "right", "up", "down", "forward", "<end>", "<start>", "<ignore>"
const char* action_name(std::int64_t action);

/// Where the Causal Understanding Module sits in Seq2Seq (recipe key causal.attach).
enum class CausalAttachment {
  kInputFeature,      ///< "input_feature": (f_t, E_a(a_t)) -> f_{t+1}; fixed target (control)
  kVisualProjection,  ///< "visual_projection": (g_t, E_a(a_t)) -> g_{t+1}; learned target
  kAttendedContext,   ///< "attended_context": (h~_t, E_a(a_t)) -> f_{t+1}
};
/// "input_feature", "visual_projection", "attended_context"
const char* attachment_name(CausalAttachment attachment);
/// Inverse of attachment_name; throws DataError("recipe", "", "causal.attach", ...) otherwise.
CausalAttachment parse_causal_attachment(const std::string& name);

struct Seq2SeqConfig {
  int vocab_size = 0;         ///< tokenizer ids incl. specials (required)
  int word_embedding = 256;   ///< reference 256
  int action_embedding = 32;  ///< reference 32
  int hidden = 512;           ///< LSTM hidden size, reference 512
  int feature_dim = 2048;     ///< per-view feature size; 0 = no-vision mode (actions only)
  /// Size of the learned projection g_t = LayerNorm(ReLU(W f_t)) the decoder consumes instead
  /// of f_t; 0 = off (the reference decoder, parameters byte-identical to before it existed).
  int visual_projection = 0;
  double dropout = 0.5;       ///< reference 0.5, applied where the reference applies it
  bool causal = false;        ///< attach the Causal Understanding Module
  double causal_alpha = 1.0;  ///< weight of the causal loss
  CausalAttachment causal_attach = CausalAttachment::kInputFeature;
  bool causal_detach_target = true;  ///< causal.target: detached (default) or live
  /// Throws vln::DataError("recipe", "", "<recipe key>", ...) on bad values.
  void validate() const;

 private:
  void validate_causal() const;
};

struct EncoderOutput {
  torch::Tensor context;   ///< [B, L, hidden] (after dropout), L = longest instruction
  torch::Tensor pad_mask;  ///< [B, L] bool, true where the position is padding
  torch::Tensor h0, c0;    ///< [B, hidden] decoder initial state
};

struct DecoderOutput {
  torch::Tensor h, c;       ///< [B, hidden] new LSTM state (before dropout)
  torch::Tensor attention;  ///< [B, L] attention weights over the instruction
  torch::Tensor h_tilde;    ///< [B, hidden] attended context h~_t the logits are computed from
  torch::Tensor logits;     ///< [B, 6] unmasked action logits
};

/// Rows of `vectors` [vocab, dim] where `found` [vocab] (bool) is true replace `embedding`'s
/// weights; `freeze` stops the weight's training.
void copy_word_vectors(torch::nn::Embedding& embedding, const torch::Tensor& vectors,
                       const torch::Tensor& found, bool freeze);

class EncoderLSTMImpl : public torch::nn::Module {
 public:
  explicit EncoderLSTMImpl(const Seq2SeqConfig& config);
  /// tokens [B, L] int64 padded with 0; lengths [B] int64 (>= 1, on any device).
  EncoderOutput forward(const torch::Tensor& tokens, const torch::Tensor& lengths);
  /// Pre-trained word vectors: rows of `vectors` [vocab, word_embedding] where `found` [vocab]
  /// is true replace the initial embedding; `freeze` stops their training and, as
  /// Speaker-Follower does with GloVe, the dropout on the embeddings.
  void use_word_vectors(const torch::Tensor& vectors, const torch::Tensor& found, bool freeze);

 private:
  int hidden_;
  bool embedding_dropout_ = true;
  torch::nn::Embedding embedding_{nullptr};
  torch::nn::Dropout dropout_{nullptr};
  torch::nn::LSTMCell lstm_{nullptr};  ///< 1 layer, stepped with per-sequence freezing
  torch::nn::Linear encoder2decoder_{nullptr};
};
TORCH_MODULE(EncoderLSTM);

/// Luong "general" attention: score = ctx . (W_in h); h~ = tanh(W_out [weighted ctx ; h]).
class SoftDotAttentionImpl : public torch::nn::Module {
 public:
  explicit SoftDotAttentionImpl(int dim);
  /// h [B, D], context [B, L, D], pad_mask [B, L] -> (h~ [B, D], weights [B, L])
  std::pair<torch::Tensor, torch::Tensor> forward(const torch::Tensor& h,
                                                  const torch::Tensor& context,
                                                  const torch::Tensor& pad_mask);
  /// forward() for every query of a sequence at once (their weights are not returned):
  /// queries [B, L, D], context [B, R, D], pad_mask [B, R] -> h~ [B, L, D]. `running` [B, L]
  /// bool (undefined: all): the queries that count; the two linear layers run on those rows
  /// only and h~ is 0 elsewhere (the running rows' values are unchanged).
  torch::Tensor forward_sequence(const torch::Tensor& queries, const torch::Tensor& context,
                                 const torch::Tensor& pad_mask, const torch::Tensor& running = {});

 private:
  torch::nn::Linear linear_in_{nullptr}, linear_out_{nullptr};
};
TORCH_MODULE(SoftDotAttention);

/// The learned projection variant shared by the decoders (model.visual_projection):
/// g = LayerNorm(ReLU(W x)) of size `size`. Its layers are registered into the owning module as
/// "projection" and "projection_norm" (the names checkpoints hold), where the constructor is
/// called, and only when size > 0; forward() is the identity when it is off.
class LearnedProjection {
 public:
  LearnedProjection() = default;
  LearnedProjection(torch::nn::Module& owner, int input, int size);
  bool on() const { return !linear_.is_empty(); }
  torch::Tensor forward(const torch::Tensor& x);

 private:
  torch::nn::Linear linear_{nullptr};
  torch::nn::LayerNorm norm_{nullptr};
};

class AttnDecoderLSTMImpl : public torch::nn::Module {
 public:
  explicit AttnDecoderLSTMImpl(const Seq2SeqConfig& config);
  /// The decoder's visual input v_t from the view feature: feature [B, feature_dim] ->
  /// [B, visual_input_dim()]. Identity when the projection is off (an undefined feature in
  /// no-vision mode stays undefined).
  torch::Tensor project(const torch::Tensor& feature);
  /// prev_action [B] int64 in [0, 8); visual_input [B, visual_input_dim()] from project()
  /// (ignored if visual_input_dim() == 0).
  DecoderOutput forward(const torch::Tensor& prev_action, const torch::Tensor& visual_input,
                        const torch::Tensor& h, const torch::Tensor& c,
                        const EncoderOutput& encoded);
  /// E_a(actions): [B] int64 -> [B, action_embedding]
  torch::Tensor embed_action(const torch::Tensor& actions);
  /// visual_projection if on, else feature_dim (0 in no-vision mode).
  int visual_input_dim() const { return visual_input_dim_; }

 private:
  int feature_dim_;
  int visual_input_dim_;
  torch::nn::Embedding action_embedding_{nullptr};
  torch::nn::Dropout dropout_{nullptr};
  torch::nn::LSTMCell lstm_{nullptr};
  SoftDotAttention attention_{nullptr};
  torch::nn::Linear decoder2action_{nullptr};
  // Registered last, and only when on, so that the off case creates, names, orders and
  // initialises the parameters exactly as before.
  LearnedProjection projection_;
};
TORCH_MODULE(AttnDecoderLSTM);

/// The causal module's configuration for config.causal_attach (visual_dim -> target_dim):
/// input_feature feature_dim -> feature_dim (fixed statistics), visual_projection
/// visual_projection -> visual_projection (running statistics: a learned target),
/// attended_context hidden -> feature_dim (fixed statistics).
CausalModuleConfig causal_module_config(const Seq2SeqConfig& config);

/// Encoder + decoder (+ causal module when config.causal). Parameters are registered under
/// "encoder", "decoder", "causal" (the last only when enabled, so a disabled module adds none).
class Seq2SeqModelImpl : public torch::nn::Module {
 public:
  explicit Seq2SeqModelImpl(const Seq2SeqConfig& config);

  const Seq2SeqConfig& config() const { return config_; }
  EncoderLSTM encoder{nullptr};
  AttnDecoderLSTM decoder{nullptr};
  CausalModule causal{nullptr};  ///< nullptr unless config.causal

 private:
  Seq2SeqConfig config_;
};
TORCH_MODULE(Seq2SeqModel);

/// Sets logits[i, forward] = -inf where navigable_count[i] <= 1 (only the current location).
/// navigable_count: [B] int64. Returns a new tensor.
torch::Tensor mask_forward(const torch::Tensor& logits, const torch::Tensor& navigable_count);

/// Pads token sequences into [B, Lmax] int64 (pad 0) and their lengths [B] int64 (CPU).
std::pair<torch::Tensor, torch::Tensor> pad_tokens(
    const std::vector<std::vector<std::int64_t>>& sequences);

}  // namespace vln::models
