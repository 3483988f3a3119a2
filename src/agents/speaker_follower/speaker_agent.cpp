#include "vln/agents/speaker_follower/speaker_agent.hpp"

#include <algorithm>
#include <limits>

#include "vln/agents/causal_stats.hpp"
#include "vln/agents/eval_scope.hpp"
#include "vln/agents/registry.hpp"
#include "vln/agents/speaker_follower/shared.hpp"
#include "vln/core/error.hpp"
#include "vln/data/tokenizer.hpp"
#include "vln/geom/angles.hpp"

namespace vln::agents {

namespace {

// One hypothesis of the beam: its words so far and its total log-probability.
struct Hypothesis {
  std::vector<std::int64_t> words;
  double score = 0;
};

}  // namespace

SpeakerAgent::SpeakerAgent(const Workspace& workspace, torch::Device device)
    : workspace_(workspace),
      recipe_(workspace.recipe),
      device_(device),
      env_(workspace.nav_cache, workspace.features.get(),
           static_cast<std::size_t>(workspace.recipe.batch_size)) {
  check_recipe(workspace.recipe, kind());  // the registration table's combinations
  require_start_token(recipe_, *workspace.tokenizer, kind());
  decoding_ =
      speaker_decoding_rule(recipe_, *workspace.tokenizer, SpeakerCodeBase::kSpeakerFollower);
  forbidden_ = torch::tensor(decoding_.forbidden, torch::kLong).to(device);
  const auto config = sf_network_config(workspace, env_.embedding_dim(), kAttentionDim);
  torch::manual_seed(recipe_.seed);
  model_ = models::SpeakerModel(config);
  if (auto vectors = recipe_word_vectors(workspace))
    model_->decoder->use_word_vectors(vectors->first, vectors->second, recipe_.freeze_word_vectors);
  causal_ = sf_attended_view_module(recipe_, config, device_);
  model_->to(device_);
  optimizer_ = make_optimizer(recipe_, all_parameters());
}

std::vector<torch::Tensor> SpeakerAgent::all_parameters() {
  return parameters_with(*model_, causal_);
}

std::vector<std::int64_t> SpeakerAgent::targets(const std::string& instruction) const {
  const auto& tokenizer = *workspace_.tokenizer;
  std::vector<std::int64_t> out;
  if (!recipe_.empty_instruction)
    for (int id : tokenizer.encode(instruction)) out.push_back(id);
  out.push_back(tokenizer.eos_id());
  if (static_cast<int>(out.size()) > recipe_.max_instruction_length)
    out.resize(static_cast<std::size_t>(recipe_.max_instruction_length));
  return out;
}

torch::Tensor SpeakerAgent::padded_targets(
    const std::vector<const data::Episode*>& episodes) const {
  std::vector<std::vector<std::int64_t>> rows;
  for (const auto* ep : episodes) rows.push_back(targets(ep->instruction));
  return models::pad_tokens(rows).first.to(device_);  // PAD = 0 after each row's end
}

models::RouteInputs SpeakerAgent::read_routes(const std::vector<const data::Episode*>& episodes) {
  env_.reset(episodes);
  const auto batch = static_cast<std::int64_t>(episodes.size());
  std::size_t longest = 1;
  for (const auto* ep : episodes) longest = std::max(longest, ep->path.size());
  const auto steps = static_cast<std::int64_t>(longest);
  const std::int64_t dim = env_.embedding_dim(), views = geom::kViewCount;
  auto panorama = torch::zeros({batch, steps, views, dim}, torch::kFloat);
  auto actions = torch::zeros({batch, steps, dim}, torch::kFloat);
  auto mask = torch::zeros({batch, steps}, torch::kBool);
  auto m = mask.accessor<bool, 2>();
  std::vector<float> rows;
  for (std::int64_t t = 0; t < steps; ++t) {
    std::vector<int> chosen(episodes.size(), -1);
    for (std::int64_t i = 0; i < batch; ++i) {
      const auto agent = static_cast<std::size_t>(i);
      const auto& path = episodes[agent]->path;
      if (static_cast<std::size_t>(t) >= path.size()) continue;
      m[i][t] = true;
      env_.panorama_features(agent, panorama.data_ptr<float>() + (i * steps + t) * views * dim);
      const auto& o = env_.observation(agent);
      const auto next = static_cast<std::size_t>(t) + 1;
      const int action = next < path.size() ? o.action_to(path[next]) : sim::kSfStop;
      if (action < 0)
        throw DataError(episodes[agent]->instr_id, "route", "path[" + std::to_string(next) + "]",
                        "viewpoint " + path[next] + " is not a navigable candidate from " +
                            o.viewpoint + " (a route must follow the navigation graph)");
      if (action > sim::kSfStop) {
        rows.resize(static_cast<std::size_t>(o.action_count() * dim));
        env_.action_embeddings(agent, rows.data());
        std::copy_n(rows.data() + action * dim, dim,
                    actions.data_ptr<float>() + (i * steps + t) * dim);
      }
      chosen[agent] = action;
    }
    env_.step(chosen);
  }
  if (recipe_.zero_vision && env_.feature_dim() > 0) {  // keep the loc embedding
    panorama.narrow(3, 0, env_.feature_dim()).zero_();
    actions.narrow(2, 0, env_.feature_dim()).zero_();
  }
  return {panorama.to(device_), actions.to(device_), mask.to(device_)};
}

StepLosses SpeakerAgent::train_step(const std::vector<const data::Episode*>& episodes,
                                    bool diagnose) {
  model_->train();
  if (causal_) causal_->train();
  const auto route = read_routes(episodes);
  const auto encoded = model_->encoder->forward(route);
  const auto targets = padded_targets(episodes);
  const auto log_p = model_->target_log_probs(encoded, targets, workspace_.tokenizer->bos_id());
  // SF: the NLL of each word position averaged over the batch's non-PAD targets, summed.
  const auto words = targets.ne(0).sum(0).clamp_min(1).to(log_p.dtype());
  const auto nll = (-log_p.sum(0) / words).sum();
  StepLosses out;
  out.total = nll;
  out.terms.emplace_back("nll", nll);
  out.stats["words"] = targets.ne(0).sum().item<std::int64_t>();
  out.stats["route_steps"] = route.mask.sum().item<std::int64_t>();
  if (!causal_) return out;

  models::CausalLoss causal(causal_);  // f~_t, u_t -> f~_{t+1} over the route's moves
  std::vector<torch::Tensor> representations;
  for (std::int64_t t = 0; t + 1 < route.mask.size(1); ++t) {
    const auto from = encoded.attended.select(1, t), moved = route.mask.select(1, t + 1);
    causal.add(from, route.actions.select(1, t), encoded.attended.select(1, t + 1), from, moved);
    representations.push_back(from.detach().index({moved}));
  }
  out.total = out.total + causal.weighted();
  out.terms.emplace_back("causal", causal.loss());
  add_causal_stats(causal, out.stats);
  if (diagnose && !representations.empty())
    add_causal_diagnostics(causal.weighted(), nll, all_parameters(), torch::cat(representations, 0),
                           recipe::to_string(recipe_.causal_attach), out.stats);
  return out;
}

std::vector<eval::AgentResult> SpeakerAgent::decode(const std::vector<const data::Episode*>&,
                                                    const DecodeOptions&) {
  throw DataError("--run", "speaker", "agent.kind",
                  "a speaker writes instructions, it does not follow them: score it with "
                  "vln_eval --run RUN --split S (BLEU), not as a route");
}

std::vector<std::vector<std::int64_t>> SpeakerAgent::greedy(const models::SpeakerEncoding& encoded,
                                                            std::int64_t batch) {
  const auto eos = workspace_.tokenizer->eos_id();
  auto h = encoded.h0, c = encoded.c0;
  auto words = torch::full({batch}, workspace_.tokenizer->bos_id(),
                           torch::TensorOptions().dtype(torch::kLong).device(device_));
  std::vector<std::vector<std::int64_t>> out(static_cast<std::size_t>(batch));
  std::vector<bool> done(out.size(), false);
  std::size_t finished = 0;
  for (int l = 0; l < recipe_.max_instruction_length && finished < out.size(); ++l) {
    auto step = model_->decoder->forward(words, h, c, encoded);
    h = step.h;
    c = step.c;
    auto logits = step.logits;
    if (forbidden_.numel() > 0)
      logits = logits.index_fill(1, forbidden_, -std::numeric_limits<float>::infinity());
    words = logits.argmax(1);
    auto cpu = words.to(torch::kCPU);
    auto w = cpu.accessor<std::int64_t, 1>();
    for (std::size_t i = 0; i < out.size(); ++i) {
      if (done[i]) continue;
      const auto word = w[static_cast<std::int64_t>(i)];
      if (word == eos) {
        done[i] = true;
        ++finished;
      } else {
        out[i].push_back(word);
      }
    }
  }
  return out;
}

// Beam search over words: K live hypotheses per route, extended by the 2K best continuations so
// that hypotheses ending in EOS (moved to the finished list) do not shrink the beam. A route is
// done when K hypotheses finished or the best finished one beats every live one (scores only
// fall); at the length limit the best live hypothesis stands in. Scores are total
// log-probabilities (no length normalisation).
std::vector<std::vector<std::int64_t>> SpeakerAgent::beam(const models::SpeakerEncoding& encoded,
                                                          std::int64_t batch, int beam_size) {
  const std::int64_t k = beam_size, eos = workspace_.tokenizer->eos_id();
  const double minus_inf = -std::numeric_limits<double>::infinity();
  models::SpeakerEncoding e = encoded;
  e.context = encoded.context.repeat_interleave(k, 0);
  e.pad_mask = encoded.pad_mask.repeat_interleave(k, 0);
  auto h = encoded.h0.repeat_interleave(k, 0), c = encoded.c0.repeat_interleave(k, 0);
  std::vector<Hypothesis> live(static_cast<std::size_t>(batch * k));
  for (std::size_t s = 0; s < live.size(); ++s)
    if (s % static_cast<std::size_t>(k) != 0) live[s].score = minus_inf;  // one start per route
  std::vector<std::vector<Hypothesis>> finished(static_cast<std::size_t>(batch));
  std::vector<bool> done(finished.size(), false);
  auto words = torch::full({batch * k}, workspace_.tokenizer->bos_id(),
                           torch::TensorOptions().dtype(torch::kLong).device(device_));
  for (int l = 0; l < recipe_.max_instruction_length; ++l) {
    auto step = model_->decoder->forward(words, h, c, e);
    auto log_p = torch::log_softmax(step.logits, 1).to(torch::kCPU, torch::kDouble);
    if (forbidden_.numel() > 0)
      log_p.index_fill_(1, forbidden_.to(torch::kCPU), -std::numeric_limits<double>::infinity());
    std::vector<double> base(live.size());
    for (std::size_t s = 0; s < live.size(); ++s) base[s] = live[s].score;
    auto total = log_p + torch::tensor(base, torch::kDouble).unsqueeze(1);
    const auto vocab = log_p.size(1);
    auto [values, indices] = total.view({batch, k * vocab}).topk(std::min(2 * k, k * vocab), 1);
    auto v = values.accessor<double, 2>();
    auto idx = indices.accessor<std::int64_t, 2>();
    std::vector<Hypothesis> next(live.size());
    std::vector<std::int64_t> source(live.size()), next_words(live.size(), eos);
    for (std::int64_t b = 0; b < batch; ++b) {
      auto& done_b = finished[static_cast<std::size_t>(b)];
      std::int64_t filled = 0;
      for (std::int64_t r = 0; r < values.size(1) && !done[static_cast<std::size_t>(b)]; ++r) {
        if (v[b][r] == minus_inf || filled == k) break;
        const auto from = b * k + idx[b][r] / vocab, word = idx[b][r] % vocab;
        Hypothesis h_new{live[static_cast<std::size_t>(from)].words, v[b][r]};
        if (word == eos) {
          if (static_cast<std::int64_t>(done_b.size()) < k) done_b.push_back(std::move(h_new));
          continue;
        }
        h_new.words.push_back(word);
        const auto slot = static_cast<std::size_t>(b * k + filled++);
        next[slot] = std::move(h_new);
        source[slot] = from;
        next_words[slot] = word;
      }
      for (std::int64_t s = filled; s < k; ++s) {  // unused slots stay dead
        const auto slot = static_cast<std::size_t>(b * k + s);
        next[slot].score = minus_inf;
        source[slot] = b * k;
      }
      const double best_live = next[static_cast<std::size_t>(b * k)].score;
      double best_finished = minus_inf;
      for (const auto& f : done_b) best_finished = std::max(best_finished, f.score);
      if (static_cast<std::int64_t>(done_b.size()) >= k || best_finished >= best_live)
        done[static_cast<std::size_t>(b)] = true;
      if (done[static_cast<std::size_t>(b)])
        for (std::int64_t s = 0; s < k; ++s)
          next[static_cast<std::size_t>(b * k + s)].score = minus_inf;
    }
    if (std::all_of(done.begin(), done.end(), [](bool d) { return d; })) break;
    auto order = torch::tensor(source, torch::kLong).to(device_);
    h = step.h.index_select(0, order);
    c = step.c.index_select(0, order);
    words = torch::tensor(next_words, torch::kLong).to(device_);
    for (std::size_t s = 0; s < live.size(); ++s)
      if (!done[s / static_cast<std::size_t>(k)] && next[s].score != minus_inf)
        live[s] = next[s];
      else
        live[s].score = minus_inf;
    for (std::size_t b = 0; b < finished.size(); ++b)  // keep the best live for the length limit
      if (!done[b] && l + 1 == recipe_.max_instruction_length)
        finished[b].push_back(live[b * static_cast<std::size_t>(k)]);
  }
  std::vector<std::vector<std::int64_t>> out(finished.size());
  for (std::size_t b = 0; b < finished.size(); ++b) {
    VLN_CHECK(!finished[b].empty(), "beam search finished no hypothesis for route " << b);
    auto best = std::max_element(finished[b].begin(), finished[b].end(),
                                 [](const auto& x, const auto& y) { return x.score < y.score; });
    out[b] = best->words;
  }
  return out;
}

std::vector<std::vector<std::string>> SpeakerAgent::describe(
    const std::vector<const data::Episode*>& episodes, const DecodeOptions& options) {
  if (options.mode != "greedy" && options.mode != "beam")
    throw DataError("--decode", options.mode, "decode",
                    "a speaker decodes with greedy or beam, got \"" + options.mode + "\"");
  if (options.mode == "beam" && options.beam_size < 1)
    throw DataError("--beam", std::to_string(options.beam_size), "beam", "expected >= 1");
  EvalScope eval_mode(*model_);
  const auto encoded = model_->encoder->forward(read_routes(episodes));
  const auto batch = static_cast<std::int64_t>(episodes.size());
  const auto ids =
      options.mode == "beam" ? beam(encoded, batch, options.beam_size) : greedy(encoded, batch);
  std::vector<std::vector<std::string>> out;
  out.reserve(ids.size());
  for (const auto& sentence : ids)
    out.push_back(workspace_.tokenizer->tokens(std::vector<int>(sentence.begin(), sentence.end())));
  return out;
}

std::optional<InstructionNll> SpeakerAgent::instruction_nll(
    const std::vector<const data::Episode*>& episodes) {
  InstructionNll out;
  for (double log_likelihood : score(episodes)) out.sum -= log_likelihood;
  for (const auto* ep : episodes)
    out.tokens += static_cast<std::int64_t>(targets(ep->instruction).size());
  return out;
}

std::vector<double> SpeakerAgent::score(const std::vector<const data::Episode*>& episodes) {
  EvalScope eval_mode(*model_);
  std::vector<double> out;
  out.reserve(episodes.size());
  const auto chunk = static_cast<std::size_t>(recipe_.batch_size);
  for (std::size_t start = 0; start < episodes.size(); start += chunk) {
    std::vector<const data::Episode*> part(
        episodes.begin() + static_cast<std::ptrdiff_t>(start),
        episodes.begin() + static_cast<std::ptrdiff_t>(std::min(episodes.size(), start + chunk)));
    const auto encoded = model_->encoder->forward(read_routes(part));
    const auto log_p =
        model_->target_log_probs(encoded, padded_targets(part), workspace_.tokenizer->bos_id());
    auto sums = log_p.sum(1).to(torch::kCPU, torch::kDouble);
    auto s = sums.accessor<double, 1>();
    for (std::int64_t i = 0; i < sums.size(0); ++i) out.push_back(s[i]);
  }
  return out;
}

std::vector<NamedModule> SpeakerAgent::modules() {
  std::vector<NamedModule> out = {{"model", model_.get()}};
  if (causal_) out.push_back({"causal", causal_.get()});
  return out;
}

std::vector<NamedOptimizer> SpeakerAgent::optimizers() {
  return {{"optimizer", optimizer_.get()}};
}

nlohmann::json SpeakerAgent::signature() const {
  return sf_signature(workspace_, kind(), model_->config());
}

}  // namespace vln::agents
