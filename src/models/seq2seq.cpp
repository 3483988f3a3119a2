#include "vln/models/seq2seq.hpp"

#include <limits>

#include "vln/core/error.hpp"

namespace vln::models {

const char* action_name(std::int64_t action) {
  static const char* names[] = {"left",  "right", "up",      "down",
                                "forward", "<end>", "<start>", "<ignore>"};
  VLN_CHECK(action >= 0 && action < kNumActionInputs, "action " << action);
  return names[action];
}

void Seq2SeqConfig::validate() const {
  auto positive = [](int value, const char* key) {
    if (value <= 0)
      throw DataError("recipe", "", key, "expected > 0, got " + std::to_string(value));
  };
  positive(vocab_size, "tokenizer.vocab_size");
  positive(word_embedding, "model.word_embedding");
  positive(action_embedding, "model.action_embedding");
  positive(hidden, "model.hidden");
  if (feature_dim < 0)
    throw DataError("recipe", "", "data.features", "feature dimension must be >= 0");
  if (!(dropout >= 0.0 && dropout < 1.0))
    throw DataError("recipe", "", "model.dropout",
                    "expected a probability in [0, 1), got " + std::to_string(dropout));
  if (causal) CausalModuleConfig{feature_dim, action_embedding, causal_alpha, true}.validate();
}

// ---- Encoder ------------------------------------------------------------------------------
EncoderLSTMImpl::EncoderLSTMImpl(const Seq2SeqConfig& config) {
  embedding_ = register_module(
      "embedding", torch::nn::Embedding(torch::nn::EmbeddingOptions(config.vocab_size,
                                                                    config.word_embedding)
                                            .padding_idx(0)));
  dropout_ = register_module("dropout", torch::nn::Dropout(config.dropout));
  lstm_ = register_module(
      "lstm", torch::nn::LSTM(torch::nn::LSTMOptions(config.word_embedding, config.hidden)
                                  .num_layers(1)
                                  .batch_first(true)));
  encoder2decoder_ =
      register_module("encoder2decoder", torch::nn::Linear(config.hidden, config.hidden));
}

EncoderOutput EncoderLSTMImpl::forward(const torch::Tensor& tokens, const torch::Tensor& lengths) {
  VLN_CHECK(tokens.dim() == 2 && lengths.dim() == 1 && lengths.size(0) == tokens.size(0),
            "tokens " << tokens.sizes() << " lengths " << lengths.sizes());
  auto cpu_lengths = lengths.to(torch::kCPU, torch::kLong);
  auto embeds = dropout_->forward(embedding_->forward(tokens));
  auto packed = torch::nn::utils::rnn::pack_padded_sequence(embeds, cpu_lengths,
                                                            /*batch_first=*/true,
                                                            /*enforce_sorted=*/false);
  auto [packed_out, state] = lstm_->forward_with_packed_input(packed);
  auto h_last = std::get<0>(state)[-1];  // [B, H], original batch order
  auto c_last = std::get<1>(state)[-1];
  auto [context, out_lengths] = torch::nn::utils::rnn::pad_packed_sequence(
      packed_out, /*batch_first=*/true, /*padding_value=*/0.0, tokens.size(1));
  (void)out_lengths;
  EncoderOutput out;
  out.context = dropout_->forward(context);
  // Positions beyond a sequence's length are padding even if the token there is not 0.
  auto positions = torch::arange(tokens.size(1), tokens.options().dtype(torch::kLong));
  out.pad_mask = positions.unsqueeze(0).ge(cpu_lengths.to(tokens.device()).unsqueeze(1));
  out.h0 = torch::tanh(encoder2decoder_->forward(h_last));
  out.c0 = c_last;
  return out;
}

// ---- Attention ----------------------------------------------------------------------------
SoftDotAttentionImpl::SoftDotAttentionImpl(int dim) {
  linear_in_ = register_module("linear_in",
                               torch::nn::Linear(torch::nn::LinearOptions(dim, dim).bias(false)));
  linear_out_ = register_module(
      "linear_out", torch::nn::Linear(torch::nn::LinearOptions(2 * dim, dim).bias(false)));
}

std::pair<torch::Tensor, torch::Tensor> SoftDotAttentionImpl::forward(
    const torch::Tensor& h, const torch::Tensor& context, const torch::Tensor& pad_mask) {
  auto target = linear_in_->forward(h).unsqueeze(2);                // [B, D, 1]
  auto scores = torch::bmm(context, target).squeeze(2);             // [B, L]
  scores = scores.masked_fill(pad_mask, -std::numeric_limits<float>::infinity());
  auto weights = torch::softmax(scores, 1);
  auto weighted = torch::bmm(weights.unsqueeze(1), context).squeeze(1);  // [B, D]
  auto h_tilde = torch::tanh(linear_out_->forward(torch::cat({weighted, h}, 1)));
  return {h_tilde, weights};
}

// ---- Decoder ------------------------------------------------------------------------------
AttnDecoderLSTMImpl::AttnDecoderLSTMImpl(const Seq2SeqConfig& config)
    : feature_dim_(config.feature_dim) {
  action_embedding_ = register_module(
      "action_embedding", torch::nn::Embedding(kNumActionInputs, config.action_embedding));
  dropout_ = register_module("dropout", torch::nn::Dropout(config.dropout));
  lstm_ = register_module(
      "lstm", torch::nn::LSTMCell(config.action_embedding + config.feature_dim, config.hidden));
  attention_ = register_module("attention", SoftDotAttention(config.hidden));
  decoder2action_ =
      register_module("decoder2action", torch::nn::Linear(config.hidden, kNumActionOutputs));
}

torch::Tensor AttnDecoderLSTMImpl::embed_action(const torch::Tensor& actions) {
  return action_embedding_->forward(actions);
}

DecoderOutput AttnDecoderLSTMImpl::forward(const torch::Tensor& prev_action,
                                           const torch::Tensor& feature, const torch::Tensor& h,
                                           const torch::Tensor& c, const EncoderOutput& encoded) {
  auto input = embed_action(prev_action);
  if (feature_dim_ > 0) {
    VLN_CHECK(feature.dim() == 2 && feature.size(1) == feature_dim_,
              "feature " << feature.sizes() << " vs feature_dim " << feature_dim_);
    input = torch::cat({input, feature}, 1);
  }
  auto [h1, c1] = lstm_->forward(dropout_->forward(input), std::make_tuple(h, c));
  auto [h_tilde, weights] =
      attention_->forward(dropout_->forward(h1), encoded.context, encoded.pad_mask);
  DecoderOutput out;
  out.h = h1;
  out.c = c1;
  out.attention = weights;
  out.logits = decoder2action_->forward(h_tilde);
  return out;
}

// ---- Model --------------------------------------------------------------------------------
Seq2SeqModelImpl::Seq2SeqModelImpl(const Seq2SeqConfig& config) : config_(config) {
  config_.validate();
  encoder = register_module("encoder", EncoderLSTM(config_));
  decoder = register_module("decoder", AttnDecoderLSTM(config_));
  if (config_.causal) {
    causal = register_module(
        "causal", CausalModule(CausalModuleConfig{config_.feature_dim, config_.action_embedding,
                                                  config_.causal_alpha, true}));
  }
}

torch::Tensor mask_forward(const torch::Tensor& logits, const torch::Tensor& navigable_count) {
  auto blocked = navigable_count.to(logits.device()).le(1);
  auto column = torch::zeros_like(logits, logits.options().dtype(torch::kBool));
  column.select(1, kForward).copy_(blocked);
  return logits.masked_fill(column, -std::numeric_limits<float>::infinity());
}

std::pair<torch::Tensor, torch::Tensor> pad_tokens(
    const std::vector<std::vector<std::int64_t>>& sequences) {
  VLN_CHECK(!sequences.empty(), "empty batch");
  std::int64_t longest = 1;
  for (const auto& s : sequences) longest = std::max<std::int64_t>(longest, s.size());
  auto tokens = torch::zeros({static_cast<std::int64_t>(sequences.size()), longest}, torch::kLong);
  auto lengths = torch::zeros({static_cast<std::int64_t>(sequences.size())}, torch::kLong);
  auto tok = tokens.accessor<std::int64_t, 2>();
  auto len = lengths.accessor<std::int64_t, 1>();
  for (std::size_t i = 0; i < sequences.size(); ++i) {
    VLN_CHECK(!sequences[i].empty(), "empty token sequence at " << i);
    for (std::size_t j = 0; j < sequences[i].size(); ++j)
      tok[static_cast<std::int64_t>(i)][static_cast<std::int64_t>(j)] = sequences[i][j];
    len[static_cast<std::int64_t>(i)] = static_cast<std::int64_t>(sequences[i].size());
  }
  return {tokens, lengths};
}

}  // namespace vln::models
