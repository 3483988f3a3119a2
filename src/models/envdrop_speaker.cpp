#include "vln/models/envdrop_speaker.hpp"

#include <string>
#include <tuple>

#include "vln/core/error.hpp"
#include "vln/models/config_checks.hpp"
#include "vln/models/dropout_in_place.hpp"
#include "vln/models/lstm_sequence.hpp"
#include "vln/models/running_rows.hpp"

namespace vln::models {

void EnvDropSpeakerConfig::validate() const {
  require_positive(vocab_size, "tokenizer.vocab_size");
  require_positive(word_embedding, "model.word_embedding");
  require_positive(hidden, "model.hidden");
  if (hidden % 2 != 0)
    throw DataError("recipe", "", "model.hidden",
                    "the speaker's bidirectional encoder has hidden/2 units per direction: "
                    "expected an even size, got " +
                        std::to_string(hidden));
  VLN_CHECK(angle_dim > 0 && feature_dim >= 0,
            "angle_dim " << angle_dim << " feature_dim " << feature_dim);
  require_probability(dropout, "model.dropout");
  require_probability(feature_dropout, "model.feature_dropout");
}

namespace {

torch::nn::LSTM one_direction(int input, int hidden) {
  return torch::nn::LSTM(torch::nn::LSTMOptions(input, hidden).batch_first(true));
}

// Index [B, T] that reverses each row's first lengths[b] steps and leaves the padding in place.
torch::Tensor reversal_index(const torch::Tensor& lengths, std::int64_t steps) {
  auto t = torch::arange(steps, lengths.options()).unsqueeze(0);  // [1, T]
  auto len = lengths.unsqueeze(1);                                // [B, 1]
  return torch::where(t < len, len - 1 - t, t);
}

torch::Tensor reverse_within(const torch::Tensor& x, const torch::Tensor& index) {
  return x.gather(1, index.unsqueeze(2).expand_as(x));
}

}  // namespace

// ---- View attention -------------------------------------------------------------------------

ViewContextAttentionImpl::ViewContextAttentionImpl(int query_dim, int row_dim) {
  linear_in_ = register_module(
      "linear_in", torch::nn::Linear(torch::nn::LinearOptions(query_dim, row_dim).bias(false)));
  linear_out_ = register_module(
      "linear_out",
      torch::nn::Linear(torch::nn::LinearOptions(query_dim + row_dim, query_dim).bias(false)));
}

std::pair<torch::Tensor, torch::Tensor> ViewContextAttentionImpl::forward(
    const torch::Tensor& queries, const torch::Tensor& rows) {
  auto target = linear_in_->forward(queries).unsqueeze(2);        // [N, R, 1]
  auto weights = torch::softmax(torch::matmul(rows, target), 1);  // [N, V, 1]
  auto weighted = (rows * weights).sum(1);                        // [N, R]
  auto h_tilde = torch::tanh(linear_out_->forward(torch::cat({weighted, queries}, 1)));
  return {h_tilde, weighted};
}

// ---- Encoder --------------------------------------------------------------------------------

EnvDropSpeakerEncoderImpl::EnvDropSpeakerEncoderImpl(const EnvDropSpeakerConfig& config)
    : feature_dim_(config.feature_dim) {
  config.validate();
  const int half = config.hidden / 2, rows = config.row_dim();
  dropout_ = register_module("dropout", torch::nn::Dropout(config.dropout));
  feature_dropout_ = register_module("feature_dropout", torch::nn::Dropout(config.feature_dropout));
  lstm_forward_ = register_module("lstm_forward", one_direction(rows, half));
  lstm_backward_ = register_module("lstm_backward", one_direction(rows, half));
  view_attention_ = register_module("view_attention", ViewContextAttention(config.hidden, rows));
  post_forward_ = register_module("post_lstm_forward", one_direction(config.hidden, half));
  post_backward_ = register_module("post_lstm_backward", one_direction(config.hidden, half));
}

torch::Tensor EnvDropSpeakerEncoderImpl::drop_visual(const torch::Tensor& rows,
                                                     const torch::Tensor& visual_mask, bool views) {
  if (visual_mask.defined() && feature_dim_ > 0) {
    const auto last = rows.dim() - 1;
    auto visual = rows.narrow(last, 0, feature_dim_) *
                  (views && visual_mask.dim() == 3 ? visual_mask.unsqueeze(2) : visual_mask);
    return torch::cat({visual, rows.narrow(last, feature_dim_, rows.size(last) - feature_dim_)},
                      last);
  }
  // The route's tensors are the caller's, who may encode them again: dropped in a copy.
  return dropout_leading_columns(rows, feature_dim_, feature_dropout_, /*reuse_rows=*/false);
}

// One LSTM pass per direction (run_lstm, packed: each route stops at its length); the backward
// one reads each route reversed within its length, so padding never reaches a route's states
// (what packing gives the reference's LSTM). Outputs are 0 at padding.
torch::Tensor EnvDropSpeakerEncoderImpl::bidirectional(torch::nn::LSTM& forward_lstm,
                                                       torch::nn::LSTM& backward_lstm,
                                                       const torch::Tensor& x,
                                                       const torch::Tensor& lengths) {
  const auto index = reversal_index(lengths, x.size(1));
  auto valid = torch::arange(x.size(1), lengths.options()).unsqueeze(0).lt(lengths.unsqueeze(1));
  const auto batch = x.size(0);
  auto zeros = [&](torch::nn::LSTM& lstm) {
    return torch::zeros({batch, lstm->options.hidden_size()}, x.options());
  };
  auto run = [&](torch::nn::LSTM& lstm, const torch::Tensor& input) {
    return run_lstm(lstm_weights(lstm), input, zeros(lstm), zeros(lstm), valid).outputs;
  };
  auto fwd = run(forward_lstm, x);
  auto bwd = reverse_within(run(backward_lstm, reverse_within(x, index)), index);
  return torch::cat({fwd, bwd}, 2);
}

EnvDropSpeakerEncoding EnvDropSpeakerEncoderImpl::forward(const SpeakerRoute& route,
                                                          const torch::Tensor& visual_mask) {
  VLN_CHECK(route.candidates.dim() == 3 && route.views.dim() == 4 &&
                route.views.size(1) == route.candidates.size(1),
            "candidates " << route.candidates.sizes() << " views " << route.views.sizes());
  const auto batch = route.candidates.size(0), steps = route.candidates.size(1);
  const auto lengths = route.lengths.to(route.candidates.device(), torch::kLong);
  auto candidates = drop_visual(route.candidates, visual_mask, false);
  auto views = drop_visual(route.views, visual_mask, true);
  auto states =
      dropout(dropout_, bidirectional(lstm_forward_, lstm_backward_, candidates, lengths));
  auto [h_tilde, weighted] =
      view_attention_->forward(states.reshape({batch * steps, -1}),
                               views.reshape({batch * steps, views.size(2), views.size(3)}));
  auto x = dropout(dropout_, h_tilde.view({batch, steps, -1}));
  EnvDropSpeakerEncoding out;
  out.context = dropout(dropout_, bidirectional(post_forward_, post_backward_, x, lengths));
  out.pad_mask = torch::arange(steps, lengths.options()).unsqueeze(0).ge(lengths.unsqueeze(1));
  out.attended = weighted.view({batch, steps, -1});
  return out;
}

// ---- Decoder --------------------------------------------------------------------------------

EnvDropSpeakerDecoderImpl::EnvDropSpeakerDecoderImpl(const EnvDropSpeakerConfig& config)
    : hidden_(config.hidden) {
  config.validate();
  embedding_ = register_module(
      "embedding",
      torch::nn::Embedding(
          torch::nn::EmbeddingOptions(config.vocab_size, config.word_embedding).padding_idx(0)));
  dropout_ = register_module("dropout", torch::nn::Dropout(config.dropout));
  lstm_ = register_module("lstm", one_direction(config.word_embedding, config.hidden));
  attention_ = register_module("attention", SoftDotAttention(config.hidden));
  projection_ = register_module("projection", torch::nn::Linear(config.hidden, config.vocab_size));
}

EnvDropSpeakerStep EnvDropSpeakerDecoderImpl::forward(const torch::Tensor& words,
                                                      const EnvDropSpeakerEncoding& encoded,
                                                      const torch::Tensor& h,
                                                      const torch::Tensor& c,
                                                      const torch::Tensor& running) {
  auto embeds = dropout(dropout_, embedding_->forward(words));
  auto zeros = [&] { return torch::zeros({words.size(0), hidden_}, embeds.options()); };
  auto run = run_lstm(lstm_weights(lstm_), embeds, h.defined() ? h.squeeze(0) : zeros(),
                      c.defined() ? c.squeeze(0) : zeros(), running);
  auto attended = attention_->forward_sequence(dropout(dropout_, run.outputs), encoded.context,
                                               encoded.pad_mask, running);
  const RunningRows rows(running);  // the projection too: only where logits count
  EnvDropSpeakerStep out;
  out.logits = rows.scatter(projection_->forward(rows.gather(dropout(dropout_, attended))),
                            words.size(0), words.size(1));
  out.h = run.h.unsqueeze(0);  // [1, B, H], the LSTM module's state layout
  out.c = run.c.unsqueeze(0);
  return out;
}

// ---- Model ----------------------------------------------------------------------------------

EnvDropSpeakerModelImpl::EnvDropSpeakerModelImpl(const EnvDropSpeakerConfig& config)
    : config_(config) {
  config_.validate();
  encoder = register_module("encoder", EnvDropSpeakerEncoder(config_));
  decoder = register_module("decoder", EnvDropSpeakerDecoder(config_));
}

}  // namespace vln::models
