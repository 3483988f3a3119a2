#include "vln/models/speaker.hpp"

#include <string>
#include <vector>

#include "vln/core/error.hpp"
#include "vln/models/dropout_in_place.hpp"
#include "vln/models/lstm_sequence.hpp"
#include "vln/models/running_rows.hpp"

namespace vln::models {

// ---- Encoder along the route ----------------------------------------------------------------

SpeakerEncoderImpl::SpeakerEncoderImpl(const SpeakerConfig& config) : hidden_(config.hidden) {
  visual_attention_ = register_module(
      "visual_attention",
      VisualSoftDotAttention(config.hidden, config.embedding_dim, config.attention_dim));
  dropout_ = register_module("dropout", torch::nn::Dropout(config.dropout));
  lstm_ = register_module("lstm", torch::nn::LSTMCell(2 * config.embedding_dim, config.hidden));
  encoder2decoder_ =
      register_module("encoder2decoder", torch::nn::Linear(config.hidden, config.hidden));
}

SpeakerEncoding SpeakerEncoderImpl::forward(const RouteInputs& route) {
  VLN_CHECK(route.panorama.dim() == 4 && route.actions.dim() == 3 && route.mask.dim() == 2 &&
                route.mask.sizes() == route.actions.sizes().slice(0, 2),
            "panorama " << route.panorama.sizes() << " actions " << route.actions.sizes()
                        << " mask " << route.mask.sizes());
  const auto batch = route.actions.size(0), steps = route.actions.size(1);
  auto h = torch::zeros({batch, hidden_}, route.actions.options());
  auto c = torch::zeros({batch, hidden_}, route.actions.options());
  std::vector<torch::Tensor> outputs, attended;
  for (std::int64_t t = 0; t < steps; ++t) {
    auto [feature, weights] = visual_attention_->forward(h, route.panorama.select(1, t));
    auto input = dropout(dropout_, torch::cat({route.actions.select(1, t), feature}, 1));
    auto [h_next, c_next] = lstm_->forward(input, std::make_tuple(h, c));
    // A route that ended keeps its last state: the decoder starts from its real end.
    auto active = route.mask.select(1, t).unsqueeze(1);
    h = torch::where(active, h_next, h);
    c = torch::where(active, c_next, c);
    outputs.push_back(h_next * active.to(h_next.dtype()));
    attended.push_back(feature);
  }
  SpeakerEncoding out;
  out.context = dropout(dropout_, torch::stack(outputs, 1));
  out.pad_mask = route.mask.logical_not();
  out.h0 = torch::tanh(encoder2decoder_->forward(h));
  out.c0 = c;
  out.attended = torch::stack(attended, 1);
  return out;
}

// ---- Decoder --------------------------------------------------------------------------------

SpeakerDecoderImpl::SpeakerDecoderImpl(const SpeakerConfig& config) {
  embedding_ = register_module(
      "embedding",
      torch::nn::Embedding(
          torch::nn::EmbeddingOptions(config.vocab_size, config.word_embedding).padding_idx(0)));
  dropout_ = register_module("dropout", torch::nn::Dropout(config.dropout));
  lstm_ = register_module("lstm", torch::nn::LSTMCell(config.word_embedding, config.hidden));
  attention_ = register_module("attention", SoftDotAttention(config.hidden));
  projection_ = register_module("projection", torch::nn::Linear(config.hidden, config.vocab_size));
}

SpeakerStep SpeakerDecoderImpl::forward(const torch::Tensor& words, const torch::Tensor& h,
                                        const torch::Tensor& c, const SpeakerEncoding& encoded) {
  auto input = embedding_->forward(words);
  if (embedding_dropout_) input = dropout(dropout_, input);
  auto [h1, c1] = lstm_->forward(input, std::make_tuple(h, c));
  auto [h_tilde, weights] =
      attention_->forward(dropout(dropout_, h1), encoded.context, encoded.pad_mask);
  SpeakerStep out;
  out.h = h1;
  out.c = c1;
  out.logits = projection_->forward(dropout(dropout_, h_tilde));
  return out;
}

torch::Tensor SpeakerDecoderImpl::teacher_forced(const torch::Tensor& words,
                                                 const SpeakerEncoding& encoded,
                                                 const torch::Tensor& running) {
  // The LSTM reads only the words, so everything but its recurrence runs once over all steps.
  auto input = embedding_->forward(words);  // [B, L, W]
  if (embedding_dropout_) input = dropout(dropout_, input);
  auto run = run_lstm(lstm_, input, encoded.h0, encoded.c0, running);
  auto h_tilde = attention_->forward_sequence(dropout(dropout_, run.outputs), encoded.context,
                                              encoded.pad_mask, running);
  const RunningRows rows(running);  // the projection too: only where logits count
  return rows.scatter(projection_->forward(rows.gather(dropout(dropout_, h_tilde))), words.size(0),
                      words.size(1));  // [B, L, vocab]
}

void SpeakerDecoderImpl::use_word_vectors(const torch::Tensor& vectors, const torch::Tensor& found,
                                          bool freeze) {
  copy_word_vectors(embedding_, vectors, found, freeze);
  embedding_dropout_ = !freeze;
}

// ---- Model ----------------------------------------------------------------------------------

SpeakerModelImpl::SpeakerModelImpl(const SpeakerConfig& config) : config_(config) {
  config_.validate();
  encoder = register_module("encoder", SpeakerEncoder(config_));
  decoder = register_module("decoder", SpeakerDecoder(config_));
}

torch::Tensor SpeakerModelImpl::target_log_probs(const SpeakerEncoding& encoded,
                                                 const torch::Tensor& targets,
                                                 std::int64_t bos_id) {
  VLN_CHECK(targets.dim() == 2 && targets.size(0) == encoded.h0.size(0),
            "targets " << targets.sizes() << " h0 " << encoded.h0.sizes());
  // The decoder reads BOS, then each target but the last.
  auto bos = torch::full({targets.size(0), 1}, bos_id, targets.options());
  auto words = torch::cat({bos, targets.slice(1, 0, targets.size(1) - 1)}, 1);
  const auto real = targets.ne(0);  // PAD (0) contributes nothing: the LSTM skips it
  auto log_p = torch::log_softmax(decoder->teacher_forced(words, encoded, real), 2)
                   .gather(2, targets.unsqueeze(2))
                   .squeeze(2);
  return log_p * real.to(log_p.dtype());
}

}  // namespace vln::models
