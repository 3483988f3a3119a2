// Seq2Seq networks and the Causal Understanding Module (tiny sizes, CPU).
#include <gtest/gtest.h>

#include "vln/core/error.hpp"
#include "vln/models/causal_module.hpp"
#include "vln/models/seq2seq.hpp"

using namespace vln::models;

namespace {
Seq2SeqConfig tiny_config(bool causal) {
  Seq2SeqConfig c;
  c.vocab_size = 12;
  c.word_embedding = 6;
  c.action_embedding = 4;
  c.hidden = 8;
  c.feature_dim = 5;
  c.dropout = 0.5;
  c.causal = causal;
  return c;
}
std::int64_t count_parameters(torch::nn::Module& m, const std::string& prefix = "") {
  std::int64_t n = 0;
  for (const auto& p : m.named_parameters())
    if (prefix.empty() || p.key().rfind(prefix, 0) == 0) n += p.value().numel();
  return n;
}
}  // namespace

TEST(CausalModule, DisabledAddsNoParameters) {
  torch::manual_seed(0);
  Seq2SeqModel plain(tiny_config(false));
  Seq2SeqModel causal(tiny_config(true));
  EXPECT_FALSE(plain->causal);
  EXPECT_EQ(count_parameters(*plain, "causal."), 0);
  // W: [5, 5 + 4], b: [5]
  EXPECT_EQ(count_parameters(*causal, "causal."), 5 * 9 + 5);
  EXPECT_EQ(count_parameters(*causal) - count_parameters(*plain), 5 * 9 + 5);
}

TEST(CausalModule, LossIsMaskedMeanOverValidTransitionsAndDims) {
  torch::manual_seed(1);
  CausalModule module(CausalModuleConfig{3, 2, 1.0, true});
  auto visual = torch::randn({2, 3});
  auto action = torch::randn({2, 2});
  auto next = torch::randn({2, 3});
  auto valid = torch::tensor({true, false});
  CausalLoss loss(module);
  loss.add(visual, action, next, valid);
  auto predicted = module->forward(visual, action);
  double expected = (predicted[0] - next[0]).pow(2).mean().item<double>();
  EXPECT_NEAR(loss.mean().item<double>(), expected, 1e-6);
  EXPECT_EQ(loss.valid_transitions(), 1);

  // Changing an excluded row changes nothing, not even its gradient contribution.
  auto next2 = next.clone();
  next2[1] += 100.0;
  auto action2 = action.clone();
  action2[1] -= 7.0;
  CausalLoss loss2(module);
  loss2.add(visual, action2, next2, valid);
  EXPECT_DOUBLE_EQ(loss2.mean().item<double>(), loss.mean().item<double>());

  // Accumulation over steps weighs by transition count: 1 valid row + 2 valid rows.
  CausalLoss multi(module);
  multi.add(visual, action, next, valid);
  multi.add(visual, action, next, torch::tensor({true, true}));
  auto p = module->forward(visual, action);
  double sum = (p[0] - next[0]).pow(2).sum().item<double>() * 2 +
               (p[1] - next[1]).pow(2).sum().item<double>();
  EXPECT_NEAR(multi.mean().item<double>(), sum / (3 * 3), 1e-6);
  EXPECT_EQ(multi.valid_transitions(), 3);
}

TEST(CausalModule, NoValidTransitionGivesExactZero) {
  CausalModule module(CausalModuleConfig{3, 2, 1.0, true});
  CausalLoss loss(module);
  EXPECT_EQ(loss.mean().item<double>(), 0.0);
  loss.add(torch::ones({2, 3}), torch::ones({2, 2}), torch::zeros({2, 3}),
           torch::tensor({false, false}));
  EXPECT_EQ(loss.mean().item<double>(), 0.0);
}

TEST(CausalModule, GradientReachesModuleAndActionEmbedding) {
  torch::manual_seed(2);
  Seq2SeqModel model(tiny_config(true));
  auto actions = torch::tensor({kForward, kLeft}, torch::kLong);
  auto emb = model->decoder->embed_action(actions);
  CausalLoss loss(model->causal);
  loss.add(torch::randn({2, 5}), emb, torch::randn({2, 5}), torch::tensor({true, true}));
  auto value = loss.weighted();
  EXPECT_GT(value.item<double>(), 0.0);
  value.backward();
  for (const auto& p : model->named_parameters()) {
    bool expect_grad = p.key().rfind("causal.", 0) == 0 || p.key() == "decoder.action_embedding.weight";
    bool has_grad = p.value().grad().defined() && p.value().grad().abs().sum().item<double>() > 0;
    EXPECT_EQ(has_grad, expect_grad) << p.key();
  }
}

TEST(CausalModule, NoVisionModeRejected) {
  auto c = tiny_config(true);
  c.feature_dim = 0;
  try {
    c.validate();
    FAIL() << "accepted";
  } catch (const vln::DataError& e) {
    EXPECT_EQ(e.field(), "causal.enabled");
  }
}

TEST(Seq2Seq, ShapesAndBatchOneEqualsBatchN) {
  torch::manual_seed(3);
  Seq2SeqModel model(tiny_config(false));
  model->eval();  // dropout off
  auto [tokens, lengths] = pad_tokens({{3, 4, 5, 2}, {6, 2}, {7, 8, 9, 10, 11, 2}});
  EXPECT_EQ(tokens.sizes(), (std::vector<std::int64_t>{3, 6}));
  auto enc = model->encoder->forward(tokens, lengths);
  EXPECT_EQ(enc.context.sizes(), (std::vector<std::int64_t>{3, 6, 8}));
  EXPECT_EQ(enc.h0.sizes(), (std::vector<std::int64_t>{3, 8}));
  EXPECT_TRUE(enc.pad_mask[1][2].item<bool>());
  EXPECT_FALSE(enc.pad_mask[1][1].item<bool>());
  auto prev = torch::full({3}, kStart, torch::kLong);
  auto feat = torch::randn({3, 5});
  auto out = model->decoder->forward(prev, feat, enc.h0, enc.c0, enc);
  EXPECT_EQ(out.logits.sizes(), (std::vector<std::int64_t>{3, 6}));
  // attention ignores padding and sums to 1
  EXPECT_EQ(out.attention[1].slice(0, 2).abs().sum().item<double>(), 0.0);
  EXPECT_NEAR(out.attention.sum(1)[0].item<double>(), 1.0, 1e-6);

  // The second episode alone gives the same result as inside the batch.
  auto [t1, l1] = pad_tokens({{6, 2}});
  auto enc1 = model->encoder->forward(t1, l1);
  auto out1 = model->decoder->forward(prev.slice(0, 1, 2), feat.slice(0, 1, 2), enc1.h0,
                                      enc1.c0, enc1);
  EXPECT_TRUE(torch::allclose(out1.logits[0], out.logits[1], 1e-5, 1e-6));
}

TEST(Seq2Seq, ForwardMaskedWhenOnlyCurrentLocation) {
  auto logits = torch::zeros({3, 6});
  auto masked = mask_forward(logits, torch::tensor({1, 2, 0}, torch::kLong));
  EXPECT_TRUE(std::isinf(masked[0][kForward].item<float>()));
  EXPECT_EQ(masked[1][kForward].item<float>(), 0.0f);
  EXPECT_TRUE(std::isinf(masked[2][kForward].item<float>()));
  EXPECT_EQ(masked[0][kLeft].item<float>(), 0.0f);
  EXPECT_STREQ(action_name(kEnd), "<end>");
}

TEST(Seq2Seq, NoVisionModeHasActionOnlyInput) {
  auto c = tiny_config(false);
  c.feature_dim = 0;
  Seq2SeqModel model(c);
  auto [tokens, lengths] = pad_tokens({{3, 2}});
  auto enc = model->encoder->forward(tokens, lengths);
  auto out = model->decoder->forward(torch::full({1}, kStart, torch::kLong), torch::Tensor(),
                                     enc.h0, enc.c0, enc);
  EXPECT_EQ(out.logits.sizes(), (std::vector<std::int64_t>{1, 6}));
}
