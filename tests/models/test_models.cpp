// Seq2Seq networks and the Causal Understanding Module (tiny sizes, CPU).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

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

TEST(CausalModule, GradientReachesModuleAndActionEmbedding) {
  torch::manual_seed(2);
  Seq2SeqModel model(tiny_config(true));
  auto actions = torch::tensor({kForward, kLeft}, torch::kLong);
  auto emb = model->decoder->embed_action(actions);
  CausalLoss loss(model->causal);
  loss.add(torch::randn({2, 5}), emb, torch::randn({2, 5}), torch::Tensor(),
           torch::tensor({true, true}));
  auto value = loss.weighted();
  EXPECT_GT(value.item<double>(), 0.0);
  value.backward();
  for (const auto& p : model->named_parameters()) {
    bool expect_grad =
        p.key().rfind("causal.", 0) == 0 || p.key() == "decoder.action_embedding.weight";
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
  auto out1 =
      model->decoder->forward(prev.slice(0, 1, 2), feat.slice(0, 1, 2), enc1.h0, enc1.c0, enc1);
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

// ---- Visual projection --------------------------------------------------------------------
namespace {
/// FNV-1a over every parameter's name and raw bytes, in registration order.
std::uint64_t parameter_checksum(torch::nn::Module& module) {
  std::uint64_t hash = 1469598103934665603ull;
  auto mix = [&hash](const void* data, std::size_t size) {
    const auto* bytes = static_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < size; ++i) hash = (hash ^ bytes[i]) * 1099511628211ull;
  };
  for (const auto& p : module.named_parameters()) {
    mix(p.key().data(), p.key().size());
    auto t = p.value().contiguous();
    mix(t.data_ptr(), static_cast<std::size_t>(t.numel() * t.element_size()));
  }
  return hash;
}

Seq2SeqConfig projected_config(int projection) {
  auto c = tiny_config(false);
  c.visual_projection = projection;
  return c;
}

template <typename F>
std::string data_error_field(F&& f) {
  try {
    f();
  } catch (const vln::DataError& e) {
    return e.field();
  }
  return "(accepted)";
}
}  // namespace

TEST(Seq2Seq, ProjectionOffKeepsParametersByteIdentical) {
  // Checksums of the parameters (and of the RNG state after construction, read through the
  // next module's initialisation) recorded with the code before visual_projection existed
  // (commit 203fcf7), seed 42, tiny_config(false) and tiny_config(true).
  const std::uint64_t expected_params[] = {0x5e0e31796b18c251ull, 0xced01ef050b2fe09ull};
  const std::uint64_t expected_rng[] = {0xd87793217c7dc712ull, 0x8ce4488ace44126cull};
  for (int causal = 0; causal < 2; ++causal) {
    auto config = tiny_config(causal == 1);
    EXPECT_EQ(config.visual_projection, 0);  // off by default
    torch::manual_seed(42);
    Seq2SeqModel model(config);
    torch::nn::Linear next(1, 4);
    EXPECT_EQ(parameter_checksum(*model), expected_params[causal]) << "causal " << causal;
    EXPECT_EQ(parameter_checksum(*next), expected_rng[causal]) << "causal " << causal;
    for (const auto& p : model->named_parameters())
      EXPECT_EQ(p.key().find("projection"), std::string::npos) << p.key();
  }
}

TEST(Seq2Seq, ProjectionRegisteredLastWithLayerNormRows) {
  torch::manual_seed(4);
  Seq2SeqModel off(projected_config(0));
  torch::manual_seed(4);
  Seq2SeqModel on(projected_config(7));
  EXPECT_EQ(off->decoder->visual_input_dim(), 5);
  EXPECT_EQ(on->decoder->visual_input_dim(), 7);
  auto names = on->decoder->named_parameters().keys();
  ASSERT_GE(names.size(), 4u);
  EXPECT_EQ(names[names.size() - 4], "projection.weight");
  EXPECT_EQ(names[names.size() - 3], "projection.bias");
  EXPECT_EQ(names[names.size() - 2], "projection_norm.weight");
  EXPECT_EQ(names[names.size() - 1], "projection_norm.bias");
  // Parameters before the projection are initialised identically (only the LSTM input grows).
  auto off_params = off->encoder->named_parameters();
  auto on_params = on->encoder->named_parameters();
  for (const auto& p : off_params) EXPECT_TRUE(torch::equal(p.value(), on_params[p.key()]));
  EXPECT_EQ(on->decoder->named_parameters()["lstm.weight_ih"].size(1), 4 + 7);

  auto feature = torch::randn({3, 5}) * 10.0;
  EXPECT_TRUE(off->decoder->project(feature).is_same(feature));
  auto g = on->decoder->project(feature);
  ASSERT_EQ(g.sizes(), (std::vector<std::int64_t>{3, 7}));
  auto mean_rows = g.mean(1), var_rows = g.var(1, /*unbiased=*/false);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(mean_rows[i].item<double>(), 0.0, 1e-5);
    EXPECT_NEAR(var_rows[i].item<double>(), 1.0, 1e-3);  // LayerNorm eps 1e-5
  }
  // The decoder consumes g_t; handing it the raw feature is a shape error.
  on->eval();
  auto [tokens, lengths] = pad_tokens({{3, 2}, {4, 5, 2}, {6, 2}});
  auto enc = on->encoder->forward(tokens, lengths);
  auto prev = torch::full({3}, kStart, torch::kLong);
  EXPECT_EQ(on->decoder->forward(prev, g, enc.h0, enc.c0, enc).logits.sizes(),
            (std::vector<std::int64_t>{3, 6}));
  EXPECT_THROW(on->decoder->forward(prev, feature, enc.h0, enc.c0, enc), vln::InternalError);
}

TEST(Seq2Seq, HTildeIsWhatTheLogitsAreComputedFrom) {
  torch::manual_seed(5);
  Seq2SeqModel model(projected_config(7));
  model->eval();
  auto [tokens, lengths] = pad_tokens({{3, 4, 2}, {6, 2}});
  auto enc = model->encoder->forward(tokens, lengths);
  auto g = model->decoder->project(torch::randn({2, 5}));
  auto out =
      model->decoder->forward(torch::full({2}, kStart, torch::kLong), g, enc.h0, enc.c0, enc);
  ASSERT_EQ(out.h_tilde.sizes(), (std::vector<std::int64_t>{2, 8}));
  auto params = model->decoder->named_parameters();
  auto logits =
      torch::addmm(params["decoder2action.bias"], out.h_tilde, params["decoder2action.weight"].t());
  EXPECT_TRUE(torch::allclose(out.logits, logits, 1e-6, 1e-6));
  EXPECT_LE(out.h_tilde.abs().max().item<double>(), 1.0);  // tanh output
  EXPECT_FALSE(torch::allclose(out.h_tilde, out.h));
}

TEST(Seq2Seq, ProjectionAndAttachmentValidated) {
  EXPECT_EQ(data_error_field([] { projected_config(-1).validate(); }), "model.visual_projection");
  auto no_vision = projected_config(7);
  no_vision.feature_dim = 0;
  EXPECT_EQ(data_error_field([&] { no_vision.validate(); }), "model.visual_projection");
  auto attach = tiny_config(true);
  attach.causal_attach = CausalAttachment::kVisualProjection;
  EXPECT_EQ(data_error_field([&] { attach.validate(); }), "causal.attach");
  attach.visual_projection = 7;
  EXPECT_EQ(data_error_field([&] { attach.validate(); }), "(accepted)");
  EXPECT_EQ(data_error_field([] { parse_causal_attachment("decoder_state"); }), "causal.attach");
  for (auto a : {CausalAttachment::kInputFeature, CausalAttachment::kVisualProjection,
                 CausalAttachment::kAttendedContext})
    EXPECT_EQ(parse_causal_attachment(attachment_name(a)), a);
}

TEST(CausalModule, AttachmentsSizeThePredictor) {
  auto c = projected_config(7);
  c.causal = true;
  auto expect = [&](CausalAttachment a, int visual, int target, TargetStatistics stats) {
    c.causal_attach = a;
    auto m = causal_module_config(c);
    EXPECT_EQ(m.visual_dim, visual) << attachment_name(a);
    EXPECT_EQ(m.resolved_target_dim(), target) << attachment_name(a);
    EXPECT_EQ(m.statistics, stats) << attachment_name(a);
    Seq2SeqModel model(c);
    EXPECT_EQ(count_parameters(*model, "causal."), (visual + 4) * target + target);
    EXPECT_EQ(model->causal->target_std().size(0), target);
    EXPECT_EQ(model->named_buffers().keys().size(), 2u);  // causal.target_mean/target_std
  };
  // input_feature reads the raw f_t even when the decoder consumes the projection.
  expect(CausalAttachment::kInputFeature, 5, 5, TargetStatistics::kFixed);
  expect(CausalAttachment::kVisualProjection, 7, 7, TargetStatistics::kRunning);
  expect(CausalAttachment::kAttendedContext, 8, 5, TargetStatistics::kFixed);
}

// ---- Causal loss --------------------------------------------------------------------------
namespace {
CausalModuleConfig small_causal(TargetStatistics stats = TargetStatistics::kFixed) {
  CausalModuleConfig c;
  c.visual_dim = 3;
  c.action_dim = 2;
  c.statistics = stats;
  return c;
}
}  // namespace

TEST(CausalLoss, PerfectPredictorHasR2One) {
  torch::manual_seed(6);
  CausalModule module(small_causal());
  module->set_target_statistics(torch::tensor({1.0f, -2.0f, 0.5f}),
                                torch::tensor({2.0f, 0.5f, 3.0f}));
  CausalLoss loss(module);
  for (int step = 0; step < 3; ++step) {
    auto visual = torch::randn({4, 3}), action = torch::randn({4, 2});
    torch::Tensor next;
    {
      torch::NoGradGuard no_grad;  // the target the predictor hits exactly, in raw units
      next = module->forward(visual, action) * module->target_std() + module->target_mean();
    }
    loss.add(visual, action, next, torch::randn({4, 3}), torch::tensor({true, true, false, true}));
  }
  EXPECT_NEAR(loss.r2(), 1.0, 1e-6);
  EXPECT_NEAR(loss.r2_vs_copy(), 1.0, 1e-6);
  EXPECT_NEAR(loss.loss().item<double>(), 0.0, 1e-10);
  EXPECT_NEAR(loss.mse_per_dim(), 0.0, 1e-10);
  EXPECT_EQ(loss.valid_transitions(), 9);
  EXPECT_EQ(loss.steps(), 3);
}

TEST(CausalLoss, CopyBaselinePredictorHasZeroR2VsCopy) {
  torch::manual_seed(7);
  CausalModule module(small_causal());
  auto mean = torch::tensor({0.5f, 1.0f, -1.0f}), std = torch::tensor({2.0f, 4.0f, 0.5f});
  module->set_target_statistics(mean, std);
  {  // predictor(visual, action) = (visual - mean) / std = standardise(copy_source = visual)
    torch::NoGradGuard no_grad;
    auto params = module->named_parameters();
    params["predictor.weight"].zero_();
    params["predictor.weight"].narrow(1, 0, 3).copy_(torch::diag(1.0 / std));
    params["predictor.bias"].copy_(-mean / std);
  }
  CausalLoss loss(module);
  double sse = 0, ss_target = 0;
  for (int step = 0; step < 2; ++step) {
    auto visual = torch::randn({5, 3}) * 3.0, next = torch::randn({5, 3}) * 3.0;
    loss.add(visual, torch::randn({5, 2}), next, visual, torch::ones({5}, torch::kBool));
    auto y = (next - mean) / std, pred = (visual - mean) / std;
    sse += (pred - y).pow(2).sum().item<double>();
    ss_target += y.pow(2).sum().item<double>();
  }
  EXPECT_NEAR(loss.r2_vs_copy(), 0.0, 1e-6);
  EXPECT_NEAR(loss.r2(), 1.0 - sse / ss_target, 1e-6);
  EXPECT_NEAR(loss.mse_per_dim(), sse / (10 * 3), 1e-5);
  CausalLoss without_copy(module);
  without_copy.add(torch::randn({2, 3}), torch::randn({2, 2}), torch::randn({2, 3}),
                   torch::Tensor(), torch::ones({2}, torch::kBool));
  EXPECT_TRUE(std::isnan(without_copy.r2_vs_copy()));
  EXPECT_FALSE(std::isnan(without_copy.r2()));
}

TEST(CausalLoss, SumOverStepsOfPerStepBatchMeans) {
  torch::manual_seed(8);
  CausalModule module(small_causal());
  module->set_target_statistics(torch::tensor({0.2f, 0.0f, -0.3f}), torch::full({3}, 1.5f));
  auto visual = torch::randn({2, 3}), action = torch::randn({2, 2}), next = torch::randn({2, 3});
  auto both = torch::tensor({true, true}), first = torch::tensor({true, false});
  CausalLoss one(module), two(module);
  one.add(visual, action, next, {}, both);
  two.add(visual, action, next, {}, both);
  two.add(visual, action, next, {}, both);
  EXPECT_NEAR(two.loss().item<double>(), 2.0 * one.loss().item<double>(), 1e-6);
  EXPECT_GT(one.loss().item<double>(), 0.0);

  // One step with one valid row plus one with two: each step is its own mean, not pooled.
  auto per_row = (module->forward(visual, action) - module->standardise(next)).pow(2).mean(1);
  CausalLoss mixed(module);
  mixed.add(visual, action, next, {}, first);
  mixed.add(visual, action, next, {}, both);
  const double r0 = per_row[0].item<double>(), r1 = per_row[1].item<double>();
  EXPECT_NEAR(mixed.loss().item<double>(), r0 + (r0 + r1) / 2.0, 1e-6);
  EXPECT_EQ(mixed.valid_transitions(), 3);

  // A step without valid rows adds an exact zero that is still part of the graph.
  CausalLoss empty(module);
  EXPECT_EQ(empty.loss().item<double>(), 0.0);
  empty.add(visual, action, next, {}, torch::tensor({false, false}));
  EXPECT_EQ(empty.loss().item<double>(), 0.0);
  EXPECT_TRUE(empty.loss().requires_grad());
  EXPECT_TRUE(std::isnan(empty.r2()));
  mixed.add(visual, action, next, {}, torch::tensor({false, false}));
  EXPECT_NEAR(mixed.loss().item<double>(), r0 + (r0 + r1) / 2.0, 1e-6);
  EXPECT_EQ(mixed.steps(), 3);

  auto weighted_config = small_causal();
  weighted_config.alpha = 0.25;
  CausalModule weighted_module(weighted_config);
  CausalLoss weighted(weighted_module);
  weighted.add(visual, action, next, {}, both);
  EXPECT_NEAR(weighted.weighted().item<double>(), 0.25 * weighted.loss().item<double>(), 1e-7);
}

TEST(CausalLoss, MaskedRowsGetZeroGradient) {
  torch::manual_seed(9);
  CausalModule module(small_causal());
  auto visual = torch::randn({3, 3}).requires_grad_(true);
  auto action = torch::randn({3, 2}).requires_grad_(true);
  auto valid = torch::tensor({true, false, true});
  CausalLoss loss(module);
  loss.add(visual, action, torch::randn({3, 3}), {}, valid);
  loss.loss().backward();
  EXPECT_EQ(visual.grad()[1].abs().sum().item<double>(), 0.0);
  EXPECT_EQ(action.grad()[1].abs().sum().item<double>(), 0.0);
  EXPECT_GT(visual.grad()[0].abs().sum().item<double>(), 0.0);
  EXPECT_GT(action.grad()[2].abs().sum().item<double>(), 0.0);
}

TEST(CausalLoss, DetachedTargetGetsNoGradientLiveTargetDoes) {
  for (bool detach : {true, false}) {
    torch::manual_seed(10);
    auto config = small_causal(TargetStatistics::kRunning);
    config.detach_target = detach;
    CausalModule module(config);  // train mode: the running update runs after the loss
    auto target = torch::randn({4, 3}).requires_grad_(true);
    CausalLoss loss(module);
    loss.add(torch::randn({4, 3}), torch::randn({4, 2}), target, {},
             torch::ones({4}, torch::kBool));
    loss.add(torch::randn({4, 3}), torch::randn({4, 2}), target * 2.0, {},
             torch::ones({4}, torch::kBool));
    loss.loss().backward();  // would throw if the in-place statistics update broke the graph
    if (detach) {
      EXPECT_FALSE(target.grad().defined());
    } else {
      ASSERT_TRUE(target.grad().defined());
      EXPECT_GT(target.grad().abs().sum().item<double>(), 0.0);
    }
  }
}

TEST(CausalLoss, RunningStatisticsUpdateOnlyInTrainModeAndConverge) {
  auto run = [](bool train, TargetStatistics stats) {
    torch::manual_seed(11);
    CausalModule module(small_causal(stats));
    module->train(train);
    const auto mean = torch::tensor({3.0f, -1.0f, 0.0f}), std = torch::tensor({2.0f, 0.5f, 1.0f});
    for (int step = 0; step < 300; ++step) {
      auto next = torch::randn({64, 3}) * std + mean;
      next[7] = 1000.0;  // an invalid row never counts
      auto valid = torch::ones({64}, torch::kBool);
      valid[7] = false;
      CausalLoss loss(module);
      loss.add(torch::randn({64, 3}), torch::randn({64, 2}), next, {}, valid);
    }
    return std::make_pair(module->target_mean().clone(), module->target_std().clone());
  };
  auto [mean, std] = run(true, TargetStatistics::kRunning);
  EXPECT_TRUE(torch::allclose(mean, torch::tensor({3.0f, -1.0f, 0.0f}), 0.0, 0.1)) << mean;
  EXPECT_TRUE(torch::allclose(std, torch::tensor({2.0f, 0.5f, 1.0f}), 0.0, 0.1)) << std;
  auto [mean_again, std_again] = run(true, TargetStatistics::kRunning);
  EXPECT_TRUE(torch::equal(mean, mean_again));  // deterministic
  EXPECT_TRUE(torch::equal(std, std_again));
  for (auto [train, stats] : {std::make_pair(false, TargetStatistics::kRunning),
                              std::make_pair(true, TargetStatistics::kFixed)}) {
    auto [m, s] = run(train, stats);
    EXPECT_TRUE(torch::equal(m, torch::zeros({3}))) << train;
    EXPECT_TRUE(torch::equal(s, torch::ones({3}))) << train;
  }
  // Fewer than two valid rows: no update.
  CausalModule module(small_causal(TargetStatistics::kRunning));
  module->update_running_statistics(torch::full({2, 3}, 5.0f), torch::tensor({true, false}));
  EXPECT_TRUE(torch::equal(module->target_mean(), torch::zeros({3})));
  // Fixed statistics are floored.
  module->set_target_statistics(torch::zeros({3}), torch::tensor({0.0f, 2.0f, 1e-9f}));
  EXPECT_FLOAT_EQ(module->target_std()[0].item<float>(), CausalModuleImpl::kMinTargetStd);
  EXPECT_FLOAT_EQ(module->target_std()[1].item<float>(), 2.0f);
  EXPECT_FLOAT_EQ(module->target_std()[2].item<float>(), CausalModuleImpl::kMinTargetStd);
}

// A learned target whose dimension stops varying keeps a std of a tenth of the typical one, so
// a rare row that differs there cannot dominate the loss (EnvDrop's attended view did: 3e4).
TEST(CausalModule, RunningStdOfANearlyConstantDimensionIsFlooredRelativeToTheOthers) {
  torch::manual_seed(3);
  CausalModule module(small_causal(TargetStatistics::kRunning));
  module->train();
  auto all = torch::ones({64}, torch::kBool);
  for (int i = 0; i < 400; ++i) {
    auto next = torch::randn({64, 3});
    next.select(1, 2).fill_(0.25f);  // dimension 2: constant
    module->update_running_statistics(next, all);
  }
  const auto std = module->target_std();
  // The floor is taken from the stds before it applies, so it sits within 1 % of this one.
  const double typical = std.pow(2).mean().sqrt().item<double>();
  EXPECT_NEAR(std[0].item<float>(), 1.0, 0.1);
  EXPECT_NEAR(std[1].item<float>(), 1.0, 0.1);
  EXPECT_NEAR(std[2].item<double>() / (CausalModuleImpl::kRelativeStdFloor * typical), 1.0, 0.01);
  // A row 0.5 off the constant: standardised by at most 0.5 / (0.1 * ~0.82) ~ 6, not 500.
  auto odd = torch::tensor({{0.0f, 0.0f, 0.75f}});
  EXPECT_LT(module->standardise(odd)[0][2].item<float>(), 7.0f);
  EXPECT_GT(module->standardise(odd)[0][2].item<float>(), 5.0f);
}

TEST(CausalLoss, LearnedAttachmentsReachTheDecoderInputFeatureDoesNot) {
  for (auto attach : {CausalAttachment::kInputFeature, CausalAttachment::kVisualProjection,
                      CausalAttachment::kAttendedContext}) {
    torch::manual_seed(12);
    auto config = projected_config(7);
    config.causal = true;
    config.causal_attach = attach;
    Seq2SeqModel model(config);
    auto [tokens, lengths] = pad_tokens({{3, 4, 2}, {6, 2}});
    auto enc = model->encoder->forward(tokens, lengths);
    auto f0 = torch::randn({2, 5}), f1 = torch::randn({2, 5});
    auto g0 = model->decoder->project(f0), g1 = model->decoder->project(f1);
    auto out =
        model->decoder->forward(torch::full({2}, kStart, torch::kLong), g0, enc.h0, enc.c0, enc);
    auto action = model->decoder->embed_action(torch::tensor({kForward, kLeft}, torch::kLong));
    CausalLoss loss(model->causal);
    auto all = torch::ones({2}, torch::kBool);
    switch (attach) {
      case CausalAttachment::kInputFeature: loss.add(f0, action, f1, f0, all); break;
      case CausalAttachment::kVisualProjection: loss.add(g0, action, g1, g0, all); break;
      case CausalAttachment::kAttendedContext: loss.add(out.h_tilde, action, f1, {}, all); break;
    }
    auto projection = model->decoder->named_parameters()["projection.weight"];
    const double to_projection = gradient_norm(loss.loss(), {projection});
    const double to_encoder = gradient_norm(loss.loss(), model->encoder->parameters());
    SCOPED_TRACE(attachment_name(attach));
    EXPECT_EQ(to_projection > 0.0, attach != CausalAttachment::kInputFeature);
    EXPECT_EQ(to_encoder > 0.0, attach == CausalAttachment::kAttendedContext);
  }
}

// ---- Diagnostics --------------------------------------------------------------------------
TEST(CausalDiagnostics, CollapsedDimensionsCountsConstantColumns) {
  auto rep = torch::tensor({{1.0f, 5.0f, 0.0f}, {2.0f, 5.0f, 0.1f}, {3.0f, 5.0f, -0.1f}});
  EXPECT_EQ(collapsed_dimensions(rep, 1e-6), 1);  // column 1 is constant
  EXPECT_EQ(collapsed_dimensions(rep, 0.05), 2);  // column 2 has variance 0.01
  EXPECT_EQ(collapsed_dimensions(rep, 10.0), 3);
  EXPECT_THROW(collapsed_dimensions(torch::ones({1, 3}), 1e-6), vln::InternalError);
}

TEST(CausalDiagnostics, GradientNormRatioOnAToy) {
  auto w = torch::tensor({3.0, 4.0}, torch::kDouble).requires_grad_(true);
  auto u = torch::tensor({1.0}, torch::kDouble).requires_grad_(true);
  auto frozen = torch::tensor({2.0}, torch::kDouble);
  auto numerator = (w * torch::tensor({1.0, 2.0}, torch::kDouble)).sum();  // d/dw = (1, 2)
  auto denominator = w.pow(2).sum() / 2.0 + u.sum() * 0.0;                 // d/dw = w = (3, 4)
  EXPECT_NEAR(gradient_norm(numerator, {w, u, frozen}), std::sqrt(5.0), 1e-12);
  EXPECT_NEAR(gradient_norm_ratio(numerator, denominator, {w, u, frozen}), std::sqrt(5.0) / 5.0,
              1e-12);
  EXPECT_TRUE(std::isnan(gradient_norm_ratio(numerator, denominator, {u})));  // 0 / 0
  // x / 0: the denominator reaches w with an exactly zero gradient.
  EXPECT_EQ(gradient_norm_ratio(numerator, w.sum() * 0.0, {w}),
            std::numeric_limits<double>::infinity());
  auto reached = parameters_reached_by_both(numerator, denominator, {w, u, frozen});
  ASSERT_EQ(reached.size(), 1u);
  EXPECT_TRUE(reached[0].is_same(w));
  EXPECT_FALSE(w.grad().defined());
  EXPECT_FALSE(u.grad().defined());
  denominator.backward();  // the graph was retained
  EXPECT_TRUE(torch::allclose(w.grad(), torch::tensor({3.0, 4.0}, torch::kDouble)));
}
