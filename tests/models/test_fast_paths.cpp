// The fast forms of the recurrent and attention networks against their plain definitions:
// run_lstm against stepping the LSTMCell, the speaker's teacher-forced decoder against stepping
// forward(), the re-associated attention and scoring against projecting every row, EnvDrop's
// encoder against stepping both directions token by token.
#include <gtest/gtest.h>

#include <vector>

#include "vln/core/error.hpp"
#include "vln/models/dot_attention.hpp"
#include "vln/models/dropout_in_place.hpp"
#include "vln/models/envdrop.hpp"
#include "vln/models/lstm_sequence.hpp"
#include "vln/models/speaker.hpp"

using namespace vln::models;

namespace {

void expect_close(const torch::Tensor& actual, const torch::Tensor& expected, double tol = 1e-5) {
  ASSERT_EQ(actual.sizes(), expected.sizes());
  EXPECT_TRUE(torch::allclose(actual, expected, tol, tol))
      << "max |difference| " << (actual - expected).abs().max().item<double>();
}

torch::Tensor parameter(torch::nn::Module& module, const std::string& name) {
  auto params = module.named_parameters();
  EXPECT_TRUE(params.contains(name)) << name;
  return params[name];
}

std::vector<torch::Tensor> gradients_of(const torch::Tensor& loss,
                                        const std::vector<torch::Tensor>& inputs) {
  return torch::autograd::grad({loss}, inputs);
}

SpeakerConfig tiny_speaker() {
  SpeakerConfig c;
  c.vocab_size = 11;
  c.word_embedding = 5;
  c.hidden = 7;
  c.embedding_dim = 6;
  c.attention_dim = 4;
  c.dropout = 0.5;
  return c;
}

EnvDropConfig tiny_envdrop() {
  EnvDropConfig c;
  c.vocab_size = 9;
  c.word_embedding = 4;
  c.hidden = 6;
  return c;
}

// The plain definition run_lstm is checked against: the cell stepped token by token, a row
// frozen where `active` is false (undefined: all active), its output 0 there.
LstmSequence stepped_lstm(torch::nn::LSTMCell& cell, const torch::Tensor& inputs,
                          const torch::Tensor& h0, const torch::Tensor& c0,
                          const torch::Tensor& active = {}) {
  auto h = h0, c = c0;
  std::vector<torch::Tensor> outputs;
  for (std::int64_t t = 0; t < inputs.size(1); ++t) {
    auto [h_next, c_next] = cell->forward(inputs.select(1, t), std::make_tuple(h, c));
    if (!active.defined()) {
      h = h_next;
      c = c_next;
      outputs.push_back(h_next);
      continue;
    }
    auto on = active.select(1, t).unsqueeze(1);
    h = torch::where(on, h_next, h);
    c = torch::where(on, c_next, c);
    outputs.push_back(h_next * on.to(h_next.dtype()));
  }
  return {torch::stack(outputs, 1), h, c};
}

}  // namespace

// Both kernels of run_lstm: the CPU's plain loops (false) and the ATen ops other devices run.
class RunLstmKernels : public ::testing::TestWithParam<bool> {
 protected:
  void SetUp() override { use_portable_lstm_kernels(GetParam()); }
  void TearDown() override { use_portable_lstm_kernels(false); }
};
INSTANTIATE_TEST_SUITE_P(CpuLoopsAndPortable, RunLstmKernels, ::testing::Bool());

TEST_P(RunLstmKernels, EqualsSteppingTheCellInValuesAndGradients) {
  torch::manual_seed(3);
  torch::nn::LSTMCell cell(4, 6);
  auto inputs = torch::randn({3, 5, 4}, torch::requires_grad());
  auto h0 = torch::randn({3, 6}, torch::requires_grad()),
       c0 = torch::randn({3, 6}, torch::requires_grad());
  auto lengths = torch::tensor({5, 2, 4});
  auto active = torch::arange(5).unsqueeze(0).lt(lengths.unsqueeze(1));  // [3, 5]

  auto fast = run_lstm(cell, inputs, h0, c0, active);
  auto [stepped, h, c] = stepped_lstm(cell, inputs, h0, c0, active);
  expect_close(fast.outputs, stepped);
  expect_close(fast.h, h);
  expect_close(fast.c, c);
  EXPECT_TRUE(fast.outputs.select(1, 4)[1].eq(0).all().item<bool>());  // past row 1's end

  // Any functional of the outputs and final state: the same gradient for every parameter, the
  // inputs and the initial state.
  auto weights = torch::randn({3, 5, 6}), h_weights = torch::randn({3, 6});
  std::vector<torch::Tensor> wrt = {
      inputs, cell->weight_ih, cell->weight_hh, cell->bias_ih, cell->bias_hh, h0, c0};
  auto fast_grads =
      gradients_of((fast.outputs * weights).sum() + (fast.h * h_weights).sum() + fast.c.sum(), wrt);
  auto stepped_grads =
      gradients_of((stepped * weights).sum() + (h * h_weights).sum() + c.sum(), wrt);
  for (std::size_t i = 0; i < wrt.size(); ++i) {
    expect_close(fast_grads[i], stepped_grads[i]);
    EXPECT_GT(stepped_grads[i].abs().sum().item<double>(), 0.0) << i;
  }
}

TEST_P(RunLstmKernels, EqualsSteppingTheCellWithoutAMask) {
  torch::manual_seed(5);
  torch::nn::LSTMCell cell(3, 4);
  auto inputs = torch::randn({2, 6, 3}, torch::requires_grad());
  auto h0 = torch::randn({2, 4}), c0 = torch::randn({2, 4});
  auto fast = run_lstm(cell, inputs, h0, c0);
  auto [stepped, h, c] = stepped_lstm(cell, inputs, h0, c0);
  expect_close(fast.outputs, stepped);
  expect_close(fast.h, h);
  std::vector<torch::Tensor> wrt = {inputs, cell->weight_hh};
  auto fast_grads = gradients_of(fast.outputs.pow(2).sum() + fast.c.sum(), wrt);
  auto stepped_grads = gradients_of(stepped.pow(2).sum() + c.sum(), wrt);
  for (std::size_t i = 0; i < wrt.size(); ++i) expect_close(fast_grads[i], stepped_grads[i]);
}

// Double precision: the hand-written backward pass against autograd through the stepped cell
// to 1e-10, so a formula error cannot hide in float rounding. Two masks: rows frozen after
// their end in no particular order (run packed: rows reordered so each step's running rows are
// a prefix), and ends mixed with starts (no such order: every row runs masked).
TEST_P(RunLstmKernels, BackwardMatchesAutogradInDoublePrecision) {
  const std::vector<std::vector<int>> masks = {
      {1, 1, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0},
      {1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0}};
  for (const auto& values : masks) {
    torch::manual_seed(17);
    torch::nn::LSTMCell cell(3, 5);
    cell->to(torch::kDouble);
    auto inputs = torch::randn({4, 7, 3}, torch::dtype(torch::kDouble).requires_grad(true));
    auto h0 = torch::randn({4, 5}, torch::dtype(torch::kDouble).requires_grad(true));
    auto c0 = torch::randn({4, 5}, torch::dtype(torch::kDouble).requires_grad(true));
    auto active = torch::tensor(values, torch::kLong).view({4, 7}).to(torch::kBool);
    auto fast = run_lstm(cell, inputs, h0, c0, active);
    auto [stepped, h, c] = stepped_lstm(cell, inputs, h0, c0, active);
    expect_close(fast.outputs, stepped, 1e-10);
    expect_close(fast.h, h, 1e-10);
    expect_close(fast.c, c, 1e-10);
    auto weights = torch::randn({4, 7, 5}, torch::kDouble);
    std::vector<torch::Tensor> wrt = {inputs,          h0,           c0, cell->weight_ih,
                                      cell->weight_hh, cell->bias_hh};
    auto fast_grads =
        gradients_of((fast.outputs * weights).sum() + fast.h.sum() - fast.c.sum(), wrt);
    auto plain_grads = gradients_of((stepped * weights).sum() + h.sum() - c.sum(), wrt);
    for (std::size_t i = 0; i < wrt.size(); ++i) expect_close(fast_grads[i], plain_grads[i], 1e-10);
  }
}

TEST(RunLstm, RefusesAnEmptySequence) {
  torch::nn::LSTMCell cell(2, 3);
  EXPECT_ANY_THROW(
      run_lstm(cell, torch::zeros({1, 0, 2}), torch::zeros({1, 3}), torch::zeros({1, 3})));
}

TEST(SoftDotAttention, ForwardSequenceEqualsOneQueryAtATime) {
  torch::manual_seed(5);
  SoftDotAttention attention(6);
  auto queries = torch::randn({2, 4, 6}), context = torch::randn({2, 3, 6});
  auto pad_mask = torch::tensor({0, 0, 1}, torch::kBool).unsqueeze(0).repeat({2, 1});
  pad_mask[0][2] = false;
  auto all = attention->forward_sequence(queries, context, pad_mask);
  for (int l = 0; l < 4; ++l)
    expect_close(all.select(1, l),
                 attention->forward(queries.select(1, l), context, pad_mask).first);
}

TEST(SpeakerDecoder, TeacherForcedEqualsSteppingForward) {
  torch::manual_seed(7);
  SpeakerModel model(tiny_speaker());
  model->eval();  // dropout off: the two forms draw their masks differently
  SpeakerEncoding encoded;
  encoded.context = torch::randn({2, 3, 7});
  encoded.pad_mask = torch::tensor({0, 0, 1, 0, 0, 0}, torch::kBool).view({2, 3});
  encoded.h0 = torch::randn({2, 7});
  encoded.c0 = torch::randn({2, 7});
  auto words = torch::tensor({3, 4, 5, 0, 6, 7, 2, 9}, torch::kLong).view({2, 4});

  auto logits = model->decoder->teacher_forced(words, encoded);
  auto h = encoded.h0, c = encoded.c0;
  for (int l = 0; l < 4; ++l) {
    auto step = model->decoder->forward(words.select(1, l), h, c, encoded);
    expect_close(logits.select(1, l), step.logits);
    h = step.h;
    c = step.c;
  }
}

TEST(VisualSoftDotAttention, EqualsProjectingEveryRow) {
  torch::manual_seed(9);
  VisualSoftDotAttention attention(5, 6, 4);
  auto h = torch::randn({3, 5}), rows = torch::randn({3, 36, 6}, torch::requires_grad());
  auto [attended, weights] = attention->forward(h, rows);

  auto query = torch::nn::functional::linear(h, parameter(*attention, "linear_in_h.weight"),
                                             parameter(*attention, "linear_in_h.bias"));
  auto keys = torch::nn::functional::linear(rows, parameter(*attention, "linear_in_v.weight"),
                                            parameter(*attention, "linear_in_v.bias"));
  auto expected_weights = torch::softmax((keys * query.unsqueeze(1)).sum(2), 1);
  expect_close(weights, expected_weights);
  expect_close(attended, (rows * expected_weights.unsqueeze(2)).sum(1));
  auto w = parameter(*attention, "linear_in_v.weight");
  auto fast = gradients_of((attended * attended).sum(), {w, rows});
  auto plain =
      gradients_of(((rows * expected_weights.unsqueeze(2)).sum(1).pow(2)).sum(), {w, rows});
  expect_close(fast[0], plain[0]);
  expect_close(fast[1], plain[1]);
}

TEST(EltwiseProdScoring, EqualsProjectingEveryCandidate) {
  torch::manual_seed(11);
  EltwiseProdScoring scoring(5, 6, 4);
  auto h = torch::randn({3, 5}), actions = torch::randn({3, 7, 6});
  auto logits = scoring->forward(h, actions);
  namespace F = torch::nn::functional;
  auto target_h = F::linear(h, parameter(*scoring, "linear_in_h.weight"),
                            parameter(*scoring, "linear_in_h.bias"));
  auto target_a = F::linear(actions, parameter(*scoring, "linear_in_a.weight"),
                            parameter(*scoring, "linear_in_a.bias"));
  auto expected =
      F::linear(target_h.unsqueeze(1) * target_a, parameter(*scoring, "linear_out.weight"),
                parameter(*scoring, "linear_out.bias"))
          .squeeze(2);
  expect_close(logits, expected);
  auto w = parameter(*scoring, "linear_in_a.weight");
  expect_close(gradients_of(logits.pow(2).sum(), {w})[0],
               gradients_of(expected.pow(2).sum(), {w})[0]);
}

// EnvDrop's encoder against its plain definition: each direction's LSTMCell stepped token by
// token, a row frozen outside its length, the backward one from each row's last token.
TEST(EnvDropEncoder, EqualsSteppingBothDirectionsInValuesAndGradients) {
  torch::manual_seed(13);
  EnvDropEncoder encoder(tiny_envdrop());
  encoder->eval();  // dropout off: the two forms draw their masks differently
  auto tokens =
      torch::tensor({3, 4, 5, 6, 2, 7, 8, 0, 0, 0, 5, 0, 0, 0, 0}, torch::kLong).view({3, 5});
  auto lengths = torch::tensor({5, 3, 1}, torch::kLong);
  auto fast = encoder->forward(tokens, lengths);

  auto embeds = torch::nn::functional::embedding(tokens, parameter(*encoder, "embedding.weight"));
  auto step_direction = [&](const std::string& name, bool backward) {
    auto w_ih = parameter(*encoder, name + ".weight_ih"),
         w_hh = parameter(*encoder, name + ".weight_hh");
    auto b = parameter(*encoder, name + ".bias_ih") + parameter(*encoder, name + ".bias_hh");
    auto h = torch::zeros({3, 3}), c = torch::zeros({3, 3});
    std::vector<torch::Tensor> outputs(5);
    for (int k = 0; k < 5; ++k) {
      const int t = backward ? 4 - k : k;
      auto gates = (torch::matmul(embeds.select(1, t), w_ih.t()) + torch::matmul(h, w_hh.t()) + b)
                       .chunk(4, 1);
      auto c_next = torch::sigmoid(gates[1]) * c + torch::sigmoid(gates[0]) * torch::tanh(gates[2]);
      auto h_next = torch::sigmoid(gates[3]) * torch::tanh(c_next);
      auto on = lengths.gt(t).unsqueeze(1);
      h = torch::where(on, h_next, h);
      c = torch::where(on, c_next, c);
      outputs[static_cast<std::size_t>(t)] = h_next * on.to(torch::kFloat);
    }
    return std::make_tuple(torch::stack(outputs, 1), h, c);
  };
  auto [fwd_out, fwd_h, fwd_c] = step_direction("lstm_forward", false);
  auto [bwd_out, bwd_h, bwd_c] = step_direction("lstm_backward", true);
  auto context = torch::cat({fwd_out, bwd_out}, 2);
  expect_close(fast.context, context);
  expect_close(fast.c0, torch::cat({bwd_c, fwd_c}, 1));
  auto h0 = torch::tanh(torch::nn::functional::linear(std::get<0>(context.max(1)),
                                                      parameter(*encoder, "encoder2decoder.weight"),
                                                      parameter(*encoder, "encoder2decoder.bias")));
  expect_close(fast.h0, h0);
  EXPECT_TRUE(fast.pad_mask.equal(torch::arange(5).unsqueeze(0).ge(lengths.unsqueeze(1))));
  auto w = parameter(*encoder, "lstm_backward.weight_hh");
  auto fast_grad = gradients_of((fast.context.pow(2).sum() + fast.h0.sum()), {w})[0];
  auto plain_grad = gradients_of((context.pow(2).sum() + h0.sum()), {w})[0];
  expect_close(fast_grad, plain_grad);
  EXPECT_GT(fast_grad.abs().sum().item<double>(), 0.0);
}

// A one-layer LSTM module's own forward against run_lstm with its weights (the EnvDrop speaker's
// encoders and decoder), unmasked and, where a row has ended, on the rows still running.
TEST(RunLstm, EqualsTheLstmModuleWithItsWeights) {
  torch::manual_seed(19);
  torch::nn::LSTM lstm(torch::nn::LSTMOptions(3, 4).batch_first(true));
  auto inputs = torch::randn({2, 5, 3}, torch::requires_grad());
  auto h0 = torch::randn({2, 4}), c0 = torch::randn({2, 4});
  auto [outputs, state] = lstm->forward(inputs, std::make_tuple(h0.unsqueeze(0), c0.unsqueeze(0)));
  auto fast = run_lstm(lstm_weights(lstm), inputs, h0, c0);
  expect_close(fast.outputs, outputs);
  expect_close(fast.h, std::get<0>(state).squeeze(0));
  expect_close(fast.c, std::get<1>(state).squeeze(0));
  auto w = lstm->named_parameters()["weight_hh_l0"];
  expect_close(gradients_of(fast.outputs.pow(2).sum(), {inputs, w})[1],
               gradients_of(outputs.pow(2).sum(), {inputs, w})[1]);

  auto active = torch::tensor({1, 1, 1, 1, 1, 1, 1, 0, 0, 0}, torch::kBool).view({2, 5});
  auto masked = run_lstm(lstm_weights(lstm), inputs, h0, c0, active);
  expect_close(masked.outputs[0], outputs[0]);
  expect_close(masked.outputs[1].narrow(0, 0, 2), outputs[1].narrow(0, 0, 2));
  EXPECT_TRUE(masked.outputs[1].narrow(0, 2, 3).eq(0).all().item<bool>());
  torch::nn::LSTM two_layers(torch::nn::LSTMOptions(3, 4).num_layers(2));
  EXPECT_THROW(lstm_weights(two_layers), vln::InternalError);
}

// A teacher-forced speaker decoder told which positions count: the same logits there, in train
// mode too (the dropout masks are drawn over the same shapes in the same order), the same
// gradients of a loss over them, zeros elsewhere.
TEST(SpeakerDecoder, RunningPositionsOnlyChangeNothingWhereLogitsCount) {
  SpeakerModel model(tiny_speaker());
  model->train();
  SpeakerEncoding encoded;
  torch::manual_seed(23);
  encoded.context = torch::randn({2, 3, 7});
  encoded.pad_mask = torch::tensor({0, 0, 1, 0, 0, 0}, torch::kBool).view({2, 3});
  encoded.h0 = torch::randn({2, 7});
  encoded.c0 = torch::randn({2, 7});
  auto words = torch::tensor({3, 4, 5, 6, 7, 2, 0, 0}, torch::kLong).view({2, 4});
  auto running = words.ne(0);
  torch::manual_seed(29);
  auto all = model->decoder->teacher_forced(words, encoded);
  torch::manual_seed(29);
  auto packed = model->decoder->teacher_forced(words, encoded, running);
  auto on = running.unsqueeze(2).to(torch::kFloat);
  expect_close(packed * on, all * on);
  EXPECT_TRUE(packed.index({running.logical_not()}).eq(0).all().item<bool>());
  auto w = parameter(*model->decoder, "projection.weight");
  auto u = parameter(*model->decoder, "attention.linear_out.weight");
  auto g_all = gradients_of((all * on).pow(2).sum(), {w, u});
  auto g_packed = gradients_of((packed * on).pow(2).sum(), {w, u});
  expect_close(g_packed[0], g_all[0]);
  expect_close(g_packed[1], g_all[1]);
}

// The single-query attention's fused form against the plain one, in double precision to 1e-10
// (values and both inputs' gradients, through weighted and through weights), with a mask.
TEST(DotAttention, EqualsThePlainFormInValuesAndGradients) {
  torch::manual_seed(31);
  auto options = torch::dtype(torch::kDouble).requires_grad(true);
  auto query = torch::randn({3, 4}, options), rows = torch::randn({3, 5, 4}, options);
  auto mask =
      torch::tensor({0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 0, 1, 0, 1, 1}, torch::kBool).view({3, 5});
  auto [weighted, weights] = dot_attention(query, rows, mask);
  auto [plain_weighted, plain_weights] = dot_attention_plain(query, rows, mask);
  expect_close(weighted, plain_weighted, 1e-10);
  expect_close(weights, plain_weights, 1e-10);
  EXPECT_TRUE(weights.index({mask}).eq(0).all().item<bool>());
  auto a = torch::randn({3, 4}, torch::kDouble), c = torch::randn({3, 5}, torch::kDouble);
  auto fast = gradients_of((weighted * a).sum() + (weights * c).sum(), {query, rows});
  auto plain = gradients_of((plain_weighted * a).sum() + (plain_weights * c).sum(), {query, rows});
  expect_close(fast[0], plain[0], 1e-10);
  expect_close(fast[1], plain[1], 1e-10);
  auto again = dot_attention(query, rows, mask).first;  // only through weighted
  auto plain_again = dot_attention_plain(query, rows, mask).first;
  expect_close(gradients_of(again.pow(2).sum(), {rows})[0],
               gradients_of(plain_again.pow(2).sum(), {rows})[0], 1e-10);
}

// Fixed rows (features: no gradient wanted) skip the row gradient; the query's is unchanged.
TEST(DotAttention, RowsWithoutGradientGiveTheSameQueryGradient) {
  torch::manual_seed(33);
  auto query = torch::randn({2, 6}, torch::dtype(torch::kDouble).requires_grad(true));
  auto rows = torch::randn({2, 7, 6}, torch::kDouble);
  auto mask = torch::zeros({2, 7}, torch::kBool);
  mask[1][6] = true;
  auto a = torch::randn({2, 6}, torch::kDouble);
  auto fast = dot_attention(query, rows, mask).first;
  auto plain = dot_attention_plain(query, rows, mask).first;
  EXPECT_FALSE(rows.requires_grad());
  expect_close(gradients_of((fast * a).sum(), {query})[0],
               gradients_of((plain * a).sum(), {query})[0], 1e-10);
}

// The fused in-place dropout draws LibTorch's mask bit for bit from the same generator state,
// on a strided view (the visual columns of view rows) as on a whole tensor, and leaves the
// generator where torch::dropout_ leaves it.
TEST(DropoutInPlace, EqualsTorchDropoutBitForBit) {
  for (double p : {0.3, 0.5, 0.9}) {
    auto rows = torch::randn({4, 36, 21});
    auto fused = rows.clone(), plain = rows.clone();
    torch::manual_seed(41);
    dropout_in_place(fused.narrow(2, 0, 17), p);
    const auto after_fused = torch::rand({3});
    torch::manual_seed(41);
    auto plain_visual = plain.narrow(2, 0, 17);
    torch::dropout_(plain_visual, p, true);
    const auto after_plain = torch::rand({3});
    EXPECT_TRUE(torch::equal(fused, plain)) << "p " << p;
    EXPECT_TRUE(torch::equal(after_fused, after_plain)) << "p " << p;
    const double dropped = fused.narrow(2, 0, 17).eq(0).to(torch::kDouble).mean().item<double>();
    EXPECT_NEAR(dropped, p, 0.05);
    EXPECT_TRUE(torch::equal(fused.narrow(2, 17, 4), rows.narrow(2, 17, 4)));  // angles kept
  }
  auto whole = torch::randn({5, 7}), plain = whole.clone();
  torch::manual_seed(43);
  dropout_in_place(whole, 0.4);
  torch::manual_seed(43);
  torch::dropout_(plain, 0.4, true);
  EXPECT_TRUE(torch::equal(whole, plain));
}

// The models' dropout layers: the same values, gradients and generator state as
// torch::dropout, on a non-contiguous input that needs a gradient.
TEST(FusedDropout, EqualsTorchDropoutInValuesAndGradients) {
  auto x = torch::randn({6, 9}, torch::requires_grad());
  auto strided = x.t();  // [9, 6], not contiguous
  torch::manual_seed(47);
  auto fused = fused_dropout(strided, 0.6, true);
  const auto after_fused = torch::rand({2});
  auto g_fused = torch::autograd::grad({(fused * fused).sum()}, {x})[0];
  torch::manual_seed(47);
  auto plain = torch::dropout(strided, 0.6, true);
  const auto after_plain = torch::rand({2});
  auto g_plain = torch::autograd::grad({(plain * plain).sum()}, {x})[0];
  EXPECT_TRUE(torch::equal(fused, plain));
  EXPECT_TRUE(torch::equal(g_fused, g_plain));
  EXPECT_TRUE(torch::equal(after_fused, after_plain));
  EXPECT_GT(fused.eq(0).sum().item<int>(), 10);                            // something was dropped
  EXPECT_TRUE(torch::equal(fused_dropout(strided, 0.6, false), strided));  // evaluation: as is
}

// EnvDrop's view attention: attend() is forward()'s weighted sum, in values and gradients.
TEST(RowAttention, AttendEqualsForwardsWeightedSum) {
  torch::manual_seed(37);
  RowAttention attention(5, 6);
  auto query = torch::randn({3, 5}), rows = torch::randn({3, 36, 6}, torch::requires_grad());
  auto fast = attention->attend(query, rows);
  auto plain = attention->forward(query, rows).first;
  expect_close(fast, plain);
  auto w = parameter(*attention, "linear_in.weight");
  auto g_fast = gradients_of(fast.pow(2).sum(), {w, rows});
  auto g_plain = gradients_of(plain.pow(2).sum(), {w, rows});
  expect_close(g_fast[0], g_plain[0]);
  expect_close(g_fast[1], g_plain[1]);
}

// EnvDrop's decoder drops the visual columns of step inputs that need no gradient in place: the
// same mask (same seed), so the same logits as the copying form it takes for inputs that do.
TEST(EnvDropDecoder, InPlaceFeatureDropoutEqualsTheCopyingForm) {
  EnvDropConfig config = tiny_envdrop();
  config.action_embedding = 3;
  config.angle_dim = 4;
  config.feature_dim = 5;
  torch::manual_seed(41);
  EnvDropDecoder decoder(config);
  decoder->train();
  auto angle = torch::randn({2, 4}), views = torch::randn({2, 36, 9}),
       candidates = torch::randn({2, 3, 9});
  auto padding = torch::tensor({0, 0, 1, 0, 0, 0}, torch::kBool).view({2, 3});
  auto h = torch::randn({2, 6}), c = torch::randn({2, 6});
  EncoderOutput encoded;
  encoded.context = torch::randn({2, 4, 6});
  encoded.pad_mask = torch::zeros({2, 4}, torch::kBool);
  auto copy_views = views.clone().requires_grad_(true),
       copy_candidates = candidates.clone().requires_grad_(true);
  torch::manual_seed(43);
  auto copying = decoder->forward(angle, copy_views, copy_candidates, padding, h, c, encoded);
  torch::manual_seed(43);
  auto in_place = decoder->forward(angle, views, candidates, padding, h, c, encoded);
  expect_close(in_place.logits, copying.logits);
  expect_close(in_place.h, copying.h);
  EXPECT_FALSE(views.equal(copy_views.detach()));  // the step's own tensor took the dropout
}
