#include "vln/models/speaker_follower.hpp"

#include <limits>
#include <string>

#include "vln/core/error.hpp"
#include "vln/models/config_checks.hpp"
#include "vln/models/dropout_in_place.hpp"

namespace vln::models {

namespace {

// The encoder is Seq2Seq's; only these sizes of its configuration matter to it.
Seq2SeqConfig encoder_config(const FollowerConfig& config) {
  Seq2SeqConfig c;
  c.vocab_size = config.vocab_size;
  c.word_embedding = config.word_embedding;
  c.hidden = config.hidden;
  c.dropout = config.dropout;
  return c;
}

}  // namespace

void FollowerConfig::validate() const {
  require_positive(vocab_size, "tokenizer.vocab_size");
  require_positive(word_embedding, "model.word_embedding");
  require_positive(hidden, "model.hidden");
  // Not recipe keys: the environment's row size and the agent's constant.
  VLN_CHECK(embedding_dim > 0 && attention_dim > 0,
            "embedding_dim " << embedding_dim << " attention_dim " << attention_dim);
  if (visual_projection < 0)
    throw DataError("recipe", "", "model.visual_projection",
                    "expected >= 0 (0 = off), got " + std::to_string(visual_projection));
  require_probability(dropout, "model.dropout");
}

// ---- Visual attention -----------------------------------------------------------------------

VisualSoftDotAttentionImpl::VisualSoftDotAttentionImpl(int query_dim, int row_dim,
                                                       int attention_dim) {
  query_ = register_module("linear_in_h", torch::nn::Linear(query_dim, attention_dim));
  key_ = register_module("linear_in_v", torch::nn::Linear(row_dim, attention_dim));
}

std::pair<torch::Tensor, torch::Tensor> VisualSoftDotAttentionImpl::forward(
    const torch::Tensor& h, const torch::Tensor& rows) {
  // (W_k r + b_k) . q = r . (W_k^T q) + b_k . q: one [B, A] x [A, R] product instead of
  // projecting all N rows to A dimensions (N times fewer multiply-adds, forward and backward).
  auto query = query_->forward(h);                                   // [B, A]
  auto row_query = torch::matmul(query, key_->weight).unsqueeze(1);  // [B, 1, R]
  auto offset = torch::matmul(query, key_->bias).unsqueeze(1);       // [B, 1]
  auto scores = (rows * row_query).sum(2) + offset;                  // [B, N]
  auto weights = torch::softmax(scores, 1);
  auto attended = (rows * weights.unsqueeze(2)).sum(1);  // raw rows: [B, R]
  return {attended, weights};
}

// ---- Candidate scoring ----------------------------------------------------------------------

EltwiseProdScoringImpl::EltwiseProdScoringImpl(int hidden, int action_dim, int dot_dim) {
  hidden_in_ = register_module("linear_in_h", torch::nn::Linear(hidden, dot_dim));
  action_in_ = register_module("linear_in_a", torch::nn::Linear(action_dim, dot_dim));
  out_ = register_module("linear_out", torch::nn::Linear(dot_dim, 1));
}

torch::Tensor EltwiseProdScoringImpl::forward(const torch::Tensor& h,
                                              const torch::Tensor& actions) {
  // w . ((W_h h + b_h) * (W_a u + b_a)) + b = u . (W_a^T z) + b_a . z + b with z = w * (W_h h +
  // b_h): no projection of the K candidates (as in the visual attention).
  auto z = hidden_in_->forward(h) * out_->weight;                             // [B, D]
  auto action_query = torch::matmul(z, action_in_->weight);                   // [B, E]
  auto offset = torch::matmul(z, action_in_->bias) + out_->bias;              // [B]
  return (actions * action_query.unsqueeze(1)).sum(2) + offset.unsqueeze(1);  // [B, K]
}

// ---- Decoder --------------------------------------------------------------------------------

FollowerDecoderImpl::FollowerDecoderImpl(const FollowerConfig& config) {
  visual_attention_ = register_module(
      "visual_attention",
      VisualSoftDotAttention(config.hidden, config.attended_dim(), config.attention_dim));
  dropout_ = register_module("dropout", torch::nn::Dropout(config.dropout));
  lstm_ = register_module(
      "lstm", torch::nn::LSTMCell(config.embedding_dim + config.attended_dim(), config.hidden));
  text_attention_ = register_module("text_attention", SoftDotAttention(config.hidden));
  scoring_ = register_module(
      "scoring", EltwiseProdScoring(config.hidden, config.embedding_dim, config.attention_dim));
  projection_ = LearnedProjection(*this, config.embedding_dim, config.visual_projection);
}

FollowerStep FollowerDecoderImpl::forward(const torch::Tensor& prev_action,
                                          const torch::Tensor& panorama,
                                          const torch::Tensor& actions,
                                          const torch::Tensor& action_padding,
                                          const torch::Tensor& h, const torch::Tensor& c,
                                          const EncoderOutput& encoded) {
  VLN_CHECK(panorama.dim() == 3 && actions.dim() == 3 && action_padding.dim() == 2 &&
                action_padding.sizes() == actions.sizes().slice(0, 2),
            "panorama " << panorama.sizes() << " actions " << actions.sizes() << " padding "
                        << action_padding.sizes());
  auto rows = projection_.forward(panorama);
  auto [attended, visual_weights] = visual_attention_->forward(h, rows);  // query h_{t-1}
  auto input = dropout(dropout_, torch::cat({prev_action, attended}, 1));
  auto [h1, c1] = lstm_->forward(input, std::make_tuple(h, c));
  auto [h_tilde, text_weights] =
      text_attention_->forward(dropout(dropout_, h1), encoded.context, encoded.pad_mask);
  FollowerStep out;
  out.h = h1;
  out.c = c1;
  out.h_tilde = h_tilde;
  out.visual_attention = visual_weights;
  out.attended = attended;
  out.logits = scoring_->forward(h_tilde, actions)
                   .masked_fill(action_padding, -std::numeric_limits<float>::infinity());
  return out;
}

// ---- Model ----------------------------------------------------------------------------------

FollowerModelImpl::FollowerModelImpl(const FollowerConfig& config) : config_(config) {
  config_.validate();
  encoder = register_module("encoder", EncoderLSTM(encoder_config(config_)));
  decoder = register_module("decoder", FollowerDecoder(config_));
}

}  // namespace vln::models
