// The fast forms of the networks against their plain definitions, side by side in each
// iteration (forward + backward at the shipped recipes' sizes: batch 32, hidden 256, words 128,
// rows 36 x 256, attention 256, 60 words, a 1,000-word vocabulary). Counters: the median
// milliseconds of each form and their ratio `speedup` (plain / fast).
#include <benchmark/benchmark.h>
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <functional>
#include <vector>

#include "vln/models/dropout_in_place.hpp"
#include "vln/models/lstm_sequence.hpp"
#include "vln/models/speaker.hpp"

namespace {

constexpr int kBatch = 32, kHidden = 256, kWords = 128, kRow = 256, kSteps = 60, kVocab = 1000;

double median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

double milliseconds(const std::function<void()>& work) {
  const auto start = std::chrono::steady_clock::now();
  work();
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
      .count();
}

/// Runs both forms once per iteration and reports their medians and ratio.
void side_by_side(benchmark::State& state, const std::function<void()>& plain,
                  const std::function<void()>& fast) {
  torch::set_num_threads(1);
  std::vector<double> plain_ms, fast_ms;
  for (auto _ : state) {
    plain_ms.push_back(milliseconds(plain));
    fast_ms.push_back(milliseconds(fast));
  }
  state.counters["plain_ms"] = median(plain_ms);
  state.counters["fast_ms"] = median(fast_ms);
  state.counters["speedup"] = median(plain_ms) / median(fast_ms);
}

void BM_InstructionEncoderLstm(benchmark::State& state) {
  torch::manual_seed(1);
  torch::nn::LSTMCell cell(kWords, kHidden);
  // The word embeddings: a tensor that requires grad, as in the encoder.
  auto inputs = torch::randn({kBatch, kSteps, kWords}, torch::requires_grad());
  auto zeros = torch::zeros({kBatch, kHidden});
  auto plain = [&] {
    auto h = zeros, c = zeros;
    std::vector<torch::Tensor> outputs;
    for (int t = 0; t < kSteps; ++t) {
      std::tie(h, c) = cell->forward(inputs.select(1, t), std::make_tuple(h, c));
      outputs.push_back(h);
    }
    torch::stack(outputs, 1).sum().backward();
  };
  auto fast = [&] { vln::models::run_lstm(cell, inputs, zeros, zeros).outputs.sum().backward(); };
  side_by_side(state, plain, fast);
}

void BM_SpeakerTeacherForcedDecoder(benchmark::State& state) {
  torch::manual_seed(2);
  vln::models::SpeakerConfig config;
  config.vocab_size = kVocab;
  config.word_embedding = kWords;
  config.hidden = kHidden;
  config.embedding_dim = kRow;
  vln::models::SpeakerModel model(config);
  vln::models::SpeakerEncoding encoded;
  encoded.context = torch::randn({kBatch, 7, kHidden});
  encoded.pad_mask = torch::zeros({kBatch, 7}, torch::kBool);
  encoded.h0 = encoded.c0 = torch::zeros({kBatch, kHidden});
  auto words = torch::randint(1, kVocab, {kBatch, kSteps}, torch::kLong);
  auto plain = [&] {
    auto h = encoded.h0, c = encoded.c0;
    std::vector<torch::Tensor> logits;
    for (int l = 0; l < kSteps; ++l) {
      auto step = model->decoder->forward(words.select(1, l), h, c, encoded);
      h = step.h;
      c = step.c;
      logits.push_back(torch::log_softmax(step.logits, 1));
    }
    torch::stack(logits, 1).sum().backward();
  };
  auto fast = [&] {
    torch::log_softmax(model->decoder->teacher_forced(words, encoded), 2).sum().backward();
  };
  side_by_side(state, plain, fast);
}

void BM_PanoramaAttention(benchmark::State& state) {
  torch::manual_seed(3);
  vln::models::VisualSoftDotAttention attention(kHidden, kRow, 256);
  auto params = attention->named_parameters();
  auto h = torch::randn({kBatch, kHidden}), rows = torch::randn({kBatch, 36, kRow});
  auto plain = [&] {  // every row projected to the attention dimension
    namespace F = torch::nn::functional;
    auto query = F::linear(h, params["linear_in_h.weight"], params["linear_in_h.bias"]);
    auto keys = F::linear(rows, params["linear_in_v.weight"], params["linear_in_v.bias"]);
    auto weights = torch::softmax((keys * query.unsqueeze(1)).sum(2), 1);
    (rows * weights.unsqueeze(2)).sum(1).sum().backward();
  };
  auto fast = [&] { attention->forward(h, rows).first.sum().backward(); };
  side_by_side(state, plain, fast);
}

// EnvDrop's feature dropout at the reference size: the visual columns (2048) of 64 x 36 view
// rows of 2176, in place; LibTorch's dropout_ against the fused loop (the same mask).
void BM_FeatureDropout(benchmark::State& state) {
  auto rows = torch::randn({64, 36, 2048 + 128});
  auto visual = rows.narrow(2, 0, 2048);
  auto plain = [&] { torch::dropout_(visual, 0.3, true); };
  auto fast = [&] { vln::models::dropout_in_place(visual, 0.3); };
  side_by_side(state, plain, fast);
}

}  // namespace

BENCHMARK(BM_FeatureDropout)->Unit(benchmark::kMillisecond)->MinTime(1.0);
BENCHMARK(BM_InstructionEncoderLstm)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_SpeakerTeacherForcedDecoder)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_PanoramaAttention)->Unit(benchmark::kMillisecond)->MinTime(1.0);
