#include "vln/models/envdrop.hpp"

#include <limits>
#include <string>
#include <tuple>
#include <vector>

#include "vln/core/error.hpp"
#include "vln/models/config_checks.hpp"
#include "vln/models/dot_attention.hpp"
#include "vln/models/dropout_in_place.hpp"
#include "vln/models/lstm_sequence.hpp"

namespace vln::models {

void EnvDropConfig::validate() const {
  require_positive(vocab_size, "tokenizer.vocab_size");
  require_positive(word_embedding, "model.word_embedding");
  require_positive(action_embedding, "model.action_embedding");
  require_positive(hidden, "model.hidden");
  if (hidden % 2 != 0)
    throw DataError("recipe", "", "model.hidden",
                    "the bidirectional encoder has hidden/2 units per direction: expected an "
                    "even size, got " +
                        std::to_string(hidden));
  VLN_CHECK(angle_dim > 0 && feature_dim >= 0,
            "angle_dim " << angle_dim << " feature_dim " << feature_dim);
  require_probability(dropout, "model.dropout");
  require_probability(feature_dropout, "model.feature_dropout");
  if (visual_projection < 0)
    throw DataError("recipe", "", "model.visual_projection",
                    "expected >= 0 (0 = off), got " + std::to_string(visual_projection));
  if (subout != "max" && subout != "tanh")
    throw DataError("recipe", "", "model.subout",
                    "expected \"max\" or \"tanh\", got \"" + subout + "\"");
}

// ---- Encoder --------------------------------------------------------------------------------

EnvDropEncoderImpl::EnvDropEncoderImpl(const EnvDropConfig& config)
    : direction_hidden_(config.hidden / 2), max_subout_(config.subout == "max") {
  config.validate();
  embedding_ = register_module(
      "embedding",
      torch::nn::Embedding(
          torch::nn::EmbeddingOptions(config.vocab_size, config.word_embedding).padding_idx(0)));
  dropout_ = register_module("dropout", torch::nn::Dropout(config.dropout));
  forward_lstm_ = register_module("lstm_forward",
                                  torch::nn::LSTMCell(config.word_embedding, direction_hidden_));
  backward_lstm_ = register_module("lstm_backward",
                                   torch::nn::LSTMCell(config.word_embedding, direction_hidden_));
  encoder2decoder_ =
      register_module("encoder2decoder", torch::nn::Linear(config.hidden, config.hidden));
}

// A cell run over the padded batch with each sequence frozen outside its tokens gives a packed
// LSTM's result; the backward direction runs over the time-reversed batch, so it starts at each
// sequence's last token. run_lstm: one input GEMM per direction instead of one per token.
EnvDropEncoderImpl::Direction EnvDropEncoderImpl::run(torch::nn::LSTMCell& cell,
                                                      const torch::Tensor& embeds,
                                                      const torch::Tensor& lengths, bool backward) {
  const auto batch = embeds.size(0), steps = embeds.size(1);
  auto zeros = torch::zeros({batch, direction_hidden_}, embeds.options());
  auto active = torch::arange(steps, lengths.options()).unsqueeze(0).lt(lengths.unsqueeze(1));
  if (!backward) {
    auto run = run_lstm(cell, embeds, zeros, zeros, active);
    return {run.outputs, run.h, run.c};
  }
  auto run = run_lstm(cell, embeds.flip(1), zeros, zeros, active.flip(1));
  return {run.outputs.flip(1), run.h, run.c};
}

EncoderOutput EnvDropEncoderImpl::forward(const torch::Tensor& tokens,
                                          const torch::Tensor& lengths) {
  VLN_CHECK(tokens.dim() == 2 && lengths.dim() == 1 && lengths.size(0) == tokens.size(0),
            "tokens " << tokens.sizes() << " lengths " << lengths.sizes());
  auto device_lengths = lengths.to(tokens.device(), torch::kLong);
  auto embeds = dropout(dropout_, embedding_->forward(tokens));
  auto fwd = run(forward_lstm_, embeds, device_lengths, /*backward=*/false);
  auto bwd = run(backward_lstm_, embeds, device_lengths, /*backward=*/true);
  auto context = torch::cat({fwd.outputs, bwd.outputs}, 2);  // [B, L, hidden]
  EncoderOutput out;
  auto summary = max_subout_ ? std::get<0>(context.max(1)) : torch::cat({bwd.h, fwd.h}, 1);
  out.h0 = torch::tanh(encoder2decoder_->forward(summary));
  out.c0 = torch::cat({bwd.c, fwd.c}, 1);
  out.context = dropout(dropout_, context);
  auto positions = torch::arange(tokens.size(1), tokens.options().dtype(torch::kLong));
  out.pad_mask = positions.unsqueeze(0).ge(device_lengths.unsqueeze(1));
  return out;
}

// ---- Attention over rows --------------------------------------------------------------------

RowAttentionImpl::RowAttentionImpl(int query_dim, int row_dim) {
  linear_in_ = register_module(
      "linear_in", torch::nn::Linear(torch::nn::LinearOptions(query_dim, row_dim).bias(false)));
}

std::pair<torch::Tensor, torch::Tensor> RowAttentionImpl::forward(const torch::Tensor& query,
                                                                  const torch::Tensor& rows) {
  // Broadcast multiply + sum rather than bmm (LibTorch's CPU bmm is slow for these shapes).
  auto target = linear_in_->forward(query).unsqueeze(1);  // [B, 1, R]
  auto scores = (rows * target).sum(2);                   // [B, N]
  auto weights = torch::softmax(scores, 1);
  auto weighted = (rows * weights.unsqueeze(2)).sum(1);  // [B, R]
  return {weighted, scores};
}

torch::Tensor RowAttentionImpl::attend(const torch::Tensor& query, const torch::Tensor& rows) {
  auto none_masked = torch::zeros({rows.size(0), rows.size(1)}, rows.options().dtype(torch::kBool));
  return dot_attention(linear_in_->forward(query), rows, none_masked).first;
}

// ---- Decoder --------------------------------------------------------------------------------

EnvDropDecoderImpl::EnvDropDecoderImpl(const EnvDropConfig& config)
    : feature_dim_(config.feature_dim) {
  config.validate();
  const int rows = config.read_dim();
  projection_ = LearnedProjection(*this, config.row_dim(), config.visual_projection);
  action_in_ =
      register_module("action_in", torch::nn::Linear(config.angle_dim, config.action_embedding));
  dropout_ = register_module("dropout", torch::nn::Dropout(config.dropout));
  feature_dropout_ = register_module("feature_dropout", torch::nn::Dropout(config.feature_dropout));
  view_attention_ = register_module("view_attention", RowAttention(config.hidden, rows));
  lstm_ =
      register_module("lstm", torch::nn::LSTMCell(config.action_embedding + rows, config.hidden));
  text_attention_ = register_module("text_attention", SoftDotAttention(config.hidden));
  candidate_scoring_ = register_module("candidate_scoring", RowAttention(config.hidden, rows));
}

torch::Tensor EnvDropDecoderImpl::read_rows(const torch::Tensor& rows) {
  // In place when the step's rows need no gradient: at 2048-d features a copy of every row per
  // step cost as much as the dropout.
  return projection_.forward(
      dropout_leading_columns(rows, feature_dim_, feature_dropout_, /*reuse_rows=*/true));
}

EnvDropStep EnvDropDecoderImpl::forward(const torch::Tensor& angle_input,
                                        const torch::Tensor& views, const torch::Tensor& candidates,
                                        const torch::Tensor& candidate_padding,
                                        const torch::Tensor& h_tilde, const torch::Tensor& c,
                                        const EncoderOutput& encoded) {
  VLN_CHECK(views.dim() == 3 && candidates.dim() == 3 && candidate_padding.dim() == 2 &&
                candidate_padding.sizes() == candidates.sizes().slice(0, 2) &&
                views.size(2) == candidates.size(2),
            "views " << views.sizes() << " candidates " << candidates.sizes() << " padding "
                     << candidate_padding.sizes());
  EnvDropStep out;
  out.action_embedding = dropout(dropout_, torch::tanh(action_in_->forward(angle_input)));
  auto dropped_views = read_rows(views);
  out.attended = view_attention_->attend(dropout(dropout_, h_tilde), dropped_views);
  std::tie(out.h, out.c) = lstm_->forward(torch::cat({out.action_embedding, out.attended}, 1),
                                          std::make_tuple(h_tilde, c));
  out.h_tilde =
      text_attention_->forward(dropout(dropout_, out.h), encoded.context, encoded.pad_mask).first;
  out.candidates = read_rows(candidates);
  out.logits = candidate_scoring_->forward(dropout(dropout_, out.h_tilde), out.candidates)
                   .second.masked_fill(candidate_padding, -std::numeric_limits<float>::infinity());
  return out;
}

// ---- Critic ---------------------------------------------------------------------------------

EnvDropCriticImpl::EnvDropCriticImpl(int hidden, double dropout) {
  in_ = register_module("hidden_layer", torch::nn::Linear(hidden, hidden));
  dropout_ = register_module("dropout", torch::nn::Dropout(dropout));
  out_ = register_module("value_layer", torch::nn::Linear(hidden, 1));
}

torch::Tensor EnvDropCriticImpl::forward(const torch::Tensor& h) {
  return out_->forward(dropout(dropout_, torch::relu(in_->forward(h)))).squeeze(1);
}

// ---- Listener -------------------------------------------------------------------------------

EnvDropListenerImpl::EnvDropListenerImpl(const EnvDropConfig& config) : config_(config) {
  config_.validate();
  encoder = register_module("encoder", EnvDropEncoder(config_));
  decoder = register_module("decoder", EnvDropDecoder(config_));
  critic = register_module("critic", EnvDropCritic(config_.hidden, config_.dropout));
}

}  // namespace vln::models
