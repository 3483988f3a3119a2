#include "vln/models/seq2seq.hpp"

#include <limits>

#include "vln/core/error.hpp"
#include "vln/models/config_checks.hpp"
#include "vln/models/dot_attention.hpp"
#include "vln/models/dropout_in_place.hpp"
#include "vln/models/lstm_sequence.hpp"
#include "vln/models/running_rows.hpp"

namespace vln::models {

const char* action_name(std::int64_t action) {
  static const char* names[] = {"left",    "right", "up",      "down",
                                "forward", "<end>", "<start>", "<ignore>"};
  VLN_CHECK(action >= 0 && action < kNumActionInputs, "action " << action);
  return names[action];
}

const char* attachment_name(CausalAttachment attachment) {
  switch (attachment) {
    case CausalAttachment::kInputFeature: return "input_feature";
    case CausalAttachment::kVisualProjection: return "visual_projection";
    case CausalAttachment::kAttendedContext: return "attended_context";
  }
  VLN_CHECK(false, "attachment " << static_cast<int>(attachment));
  return "";
}

CausalAttachment parse_causal_attachment(const std::string& name) {
  for (auto a : {CausalAttachment::kInputFeature, CausalAttachment::kVisualProjection,
                 CausalAttachment::kAttendedContext})
    if (name == attachment_name(a)) return a;
  throw DataError(
      "recipe", "", "causal.attach",
      "expected input_feature, visual_projection or attended_context, got '" + name + "'");
}

CausalModuleConfig causal_module_config(const Seq2SeqConfig& config) {
  CausalModuleConfig c;
  c.action_dim = config.action_embedding;
  c.alpha = config.causal_alpha;
  c.detach_target = config.causal_detach_target;
  switch (config.causal_attach) {
    case CausalAttachment::kInputFeature:
      c.visual_dim = config.feature_dim;  // the raw f_t, also when the projection is on
      c.target_dim = config.feature_dim;
      break;
    case CausalAttachment::kVisualProjection:
      c.visual_dim = config.visual_projection;
      c.target_dim = config.visual_projection;
      c.statistics = TargetStatistics::kRunning;
      break;
    case CausalAttachment::kAttendedContext:
      c.visual_dim = config.hidden;
      c.target_dim = config.feature_dim;
      break;
  }
  return c;
}

void Seq2SeqConfig::validate() const {
  require_positive(vocab_size, "tokenizer.vocab_size");
  require_positive(word_embedding, "model.word_embedding");
  require_positive(action_embedding, "model.action_embedding");
  require_positive(hidden, "model.hidden");
  if (feature_dim < 0)
    throw DataError("recipe", "", "data.features", "feature dimension must be >= 0");
  require_probability(dropout, "model.dropout");
  if (visual_projection < 0)
    throw DataError("recipe", "", "model.visual_projection",
                    "expected >= 0 (0 = off), got " + std::to_string(visual_projection));
  if (visual_projection > 0 && feature_dim == 0)
    throw DataError("recipe", "", "model.visual_projection",
                    "the projection needs visual features; the recipe runs in no-vision mode "
                    "(data.features empty) - set model.visual_projection 0 or give features");
  if (causal) validate_causal();
}

void Seq2SeqConfig::validate_causal() const {
  if (feature_dim == 0)  // every attachment predicts from or towards the view features
    throw DataError("recipe", "", "causal.enabled",
                    "the causal module needs visual features; the recipe runs in no-vision "
                    "mode (data.features empty) - disable causal or give features");
  if (causal_attach == CausalAttachment::kVisualProjection && visual_projection == 0)
    throw DataError("recipe", "", "causal.attach",
                    "visual_projection needs model.visual_projection > 0 (the projection size)");
  causal_module_config(*this).validate();
}

// ---- Encoder ------------------------------------------------------------------------------
EncoderLSTMImpl::EncoderLSTMImpl(const Seq2SeqConfig& config) : hidden_(config.hidden) {
  embedding_ = register_module(
      "embedding",
      torch::nn::Embedding(
          torch::nn::EmbeddingOptions(config.vocab_size, config.word_embedding).padding_idx(0)));
  dropout_ = register_module("dropout", torch::nn::Dropout(config.dropout));
  lstm_ = register_module("lstm", torch::nn::LSTMCell(config.word_embedding, config.hidden));
  encoder2decoder_ =
      register_module("encoder2decoder", torch::nn::Linear(config.hidden, config.hidden));
}

void copy_word_vectors(torch::nn::Embedding& embedding, const torch::Tensor& vectors,
                       const torch::Tensor& found, bool freeze) {
  auto& weight = embedding->weight;
  VLN_CHECK(
      vectors.sizes() == weight.sizes() && found.dim() == 1 && found.size(0) == weight.size(0),
      "word vectors " << vectors.sizes() << " found " << found.sizes() << " embedding "
                      << weight.sizes());
  {
    torch::NoGradGuard no_grad;
    weight.copy_(torch::where(found.unsqueeze(1).to(weight.device()),
                              vectors.to(weight.device(), weight.scalar_type()), weight));
  }
  if (freeze) weight.requires_grad_(false);
}

void EncoderLSTMImpl::use_word_vectors(const torch::Tensor& vectors, const torch::Tensor& found,
                                       bool freeze) {
  copy_word_vectors(embedding_, vectors, found, freeze);
  embedding_dropout_ = !freeze;
}

EncoderOutput EncoderLSTMImpl::forward(const torch::Tensor& tokens, const torch::Tensor& lengths) {
  VLN_CHECK(tokens.dim() == 2 && lengths.dim() == 1 && lengths.size(0) == tokens.size(0),
            "tokens " << tokens.sizes() << " lengths " << lengths.sizes());
  auto cpu_lengths = lengths.to(torch::kCPU, torch::kLong);
  auto embeds = embedding_->forward(tokens);
  if (embedding_dropout_) embeds = dropout(dropout_, embeds);
  // Run the cell over the padded batch and freeze each sequence's state after its last token:
  // the same result as a packed LSTM, without the packed path's per-step narrow() whose
  // backward allocates a full-size zero gradient at every step (quadratic in the length).
  const auto batch = tokens.size(0), steps = tokens.size(1);
  auto device_lengths = cpu_lengths.to(tokens.device());
  auto positions = torch::arange(steps, tokens.options().dtype(torch::kLong));
  auto active = positions.unsqueeze(0).lt(device_lengths.unsqueeze(1));  // [B, L]
  auto zeros = torch::zeros({batch, hidden_}, embeds.options());
  auto run = run_lstm(lstm_, embeds, zeros, zeros, active);
  EncoderOutput out;
  out.context = dropout(dropout_, run.outputs);  // [B, L, H]
  out.pad_mask = active.logical_not();
  out.h0 = torch::tanh(encoder2decoder_->forward(run.h));
  out.c0 = run.c;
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
  // One query per row: LibTorch's CPU bmm would run one tiny GEMM per batch row for these
  // [1 x D] x [D x L] shapes; dot_attention is one pass over the context each way.
  auto [weighted, weights] = dot_attention(linear_in_->forward(h), context, pad_mask);
  auto h_tilde = torch::tanh(linear_out_->forward(torch::cat({weighted, h}, 1)));
  return {h_tilde, weights};
}

torch::Tensor SoftDotAttentionImpl::forward_sequence(const torch::Tensor& queries,
                                                     const torch::Tensor& context,
                                                     const torch::Tensor& pad_mask,
                                                     const torch::Tensor& running) {
  // L queries at once: the dot products are real [L x D] x [D x R] GEMMs per batch row.
  const RunningRows rows(running);
  const auto batch = queries.size(0), steps = queries.size(1);
  auto targets = rows.scatter(linear_in_->forward(rows.gather(queries)), batch, steps);
  auto scores = torch::matmul(targets, context.transpose(1, 2));  // [B, L, R]
  scores = scores.masked_fill(pad_mask.unsqueeze(1), -std::numeric_limits<float>::infinity());
  auto weighted = torch::matmul(torch::softmax(scores, 2), context);  // [B, L, D]
  auto joined = torch::cat({rows.gather(weighted), rows.gather(queries)}, 1);
  return rows.scatter(torch::tanh(linear_out_->forward(joined)), batch, steps);
}

// ---- Decoder ------------------------------------------------------------------------------
AttnDecoderLSTMImpl::AttnDecoderLSTMImpl(const Seq2SeqConfig& config)
    : feature_dim_(config.feature_dim),
      visual_input_dim_(config.visual_projection > 0 ? config.visual_projection
                                                     : config.feature_dim) {
  action_embedding_ = register_module(
      "action_embedding", torch::nn::Embedding(kNumActionInputs, config.action_embedding));
  dropout_ = register_module("dropout", torch::nn::Dropout(config.dropout));
  lstm_ = register_module(
      "lstm", torch::nn::LSTMCell(config.action_embedding + visual_input_dim_, config.hidden));
  attention_ = register_module("attention", SoftDotAttention(config.hidden));
  decoder2action_ =
      register_module("decoder2action", torch::nn::Linear(config.hidden, kNumActionOutputs));
  projection_ = LearnedProjection(*this, config.feature_dim, config.visual_projection);
}

LearnedProjection::LearnedProjection(torch::nn::Module& owner, int input, int size) {
  if (size <= 0) return;
  linear_ = owner.register_module("projection", torch::nn::Linear(input, size));
  norm_ = owner.register_module("projection_norm",
                                torch::nn::LayerNorm(torch::nn::LayerNormOptions({size})));
}

torch::Tensor LearnedProjection::forward(const torch::Tensor& x) {
  if (!on()) return x;
  return norm_->forward(torch::relu(linear_->forward(x)));
}

torch::Tensor AttnDecoderLSTMImpl::project(const torch::Tensor& feature) {
  if (!projection_.on()) return feature;
  VLN_CHECK(feature.dim() == 2 && feature.size(1) == feature_dim_,
            "feature " << feature.sizes() << " vs feature_dim " << feature_dim_);
  return projection_.forward(feature);
}

torch::Tensor AttnDecoderLSTMImpl::embed_action(const torch::Tensor& actions) {
  return action_embedding_->forward(actions);
}

DecoderOutput AttnDecoderLSTMImpl::forward(const torch::Tensor& prev_action,
                                           const torch::Tensor& visual_input,
                                           const torch::Tensor& h, const torch::Tensor& c,
                                           const EncoderOutput& encoded) {
  auto input = embed_action(prev_action);
  if (visual_input_dim_ > 0) {
    VLN_CHECK(visual_input.dim() == 2 && visual_input.size(1) == visual_input_dim_,
              "visual input " << visual_input.sizes() << " vs " << visual_input_dim_);
    input = torch::cat({input, visual_input}, 1);
  }
  auto [h1, c1] = lstm_->forward(dropout(dropout_, input), std::make_tuple(h, c));
  auto [h_tilde, weights] =
      attention_->forward(dropout(dropout_, h1), encoded.context, encoded.pad_mask);
  DecoderOutput out;
  out.h = h1;
  out.c = c1;
  out.attention = weights;
  out.h_tilde = h_tilde;
  out.logits = decoder2action_->forward(h_tilde);
  return out;
}

// ---- Model --------------------------------------------------------------------------------
Seq2SeqModelImpl::Seq2SeqModelImpl(const Seq2SeqConfig& config) : config_(config) {
  config_.validate();
  encoder = register_module("encoder", EncoderLSTM(config_));
  decoder = register_module("decoder", AttnDecoderLSTM(config_));
  if (config_.causal) {
    causal = register_module("causal", CausalModule(causal_module_config(config_)));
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
