#include "vln/agents/envdrop/envdrop_speaker_agent.hpp"

#include <algorithm>
#include <limits>

#include "vln/agents/causal_stats.hpp"
#include "vln/agents/eval_scope.hpp"
#include "vln/agents/registry.hpp"
#include "vln/agents/speaker_decoding.hpp"
#include "vln/core/error.hpp"
#include "vln/data/tokenizer.hpp"
#include "vln/geom/angles.hpp"

namespace vln::agents {

namespace {

models::EnvDropSpeakerConfig network_config(const Workspace& workspace) {
  const Recipe& recipe = workspace.recipe;
  models::EnvDropSpeakerConfig config;
  config.vocab_size = workspace.tokenizer->vocab_size();
  config.word_embedding = recipe.word_embedding;
  config.hidden = recipe.hidden;
  config.angle_dim = sim::kAngleFeatureSize;
  config.feature_dim = workspace.feature_dim();
  config.dropout = recipe.dropout;
  config.feature_dropout = recipe.feature_dropout;
  return config;
}

models::CausalModule causal_module(const Recipe& recipe, const models::EnvDropSpeakerConfig& config,
                                   torch::Device device) {
  return learned_target_module(recipe, config.row_dim(), config.row_dim(), device);
}

}  // namespace

EnvDropSpeakerAgent::EnvDropSpeakerAgent(const Workspace& workspace, torch::Device device)
    : workspace_(workspace),
      recipe_(workspace.recipe),
      device_(device),
      env_(std::make_shared<const sim::PanoramaCache>(workspace.nav_cache),
           workspace.features.get(), static_cast<std::size_t>(workspace.recipe.batch_size)) {
  check_recipe(workspace.recipe, kind());  // the registration table's combinations
  require_start_token(recipe_, *workspace.tokenizer, kind());
  decoding_ = speaker_decoding_rule(recipe_, *workspace.tokenizer, SpeakerCodeBase::kEnvDrop);
  const auto config = network_config(workspace);
  torch::manual_seed(recipe_.seed);
  model_ = models::EnvDropSpeakerModel(config);
  causal_ = causal_module(recipe_, config, device_);
  model_->to(device_);
  optimizer_ = make_optimizer(recipe_, all_parameters());
}

std::vector<torch::Tensor> EnvDropSpeakerAgent::all_parameters() {
  auto params = model_->parameters();
  if (causal_)
    for (const auto& p : causal_->parameters()) params.push_back(p);
  return params;
}

std::vector<std::int64_t> EnvDropSpeakerAgent::targets(const std::string& instruction) const {
  const auto& tokenizer = *workspace_.tokenizer;
  std::vector<std::int64_t> out;
  if (!recipe_.empty_instruction)
    for (int id : tokenizer.encode(instruction)) out.push_back(id);
  out.push_back(tokenizer.eos_id());
  if (static_cast<int>(out.size()) > recipe_.max_instruction_length) {
    out.resize(static_cast<std::size_t>(std::max(recipe_.max_instruction_length, 1)));
    out.back() = tokenizer.eos_id();  // EnvDrop's tokenizer keeps EOS when it cuts
  }
  return out;
}

torch::Tensor EnvDropSpeakerAgent::padded_targets(
    const std::vector<const data::Episode*>& episodes) const {
  std::vector<std::vector<std::int64_t>> rows;
  for (const auto* ep : episodes) rows.push_back(targets(ep->instruction));
  return models::pad_tokens(rows).first.to(device_);  // PAD = 0 after each row's end
}

int EnvDropSpeakerAgent::route_step(std::size_t i, const data::Episode& episode, std::size_t t,
                                    float* out) {
  const auto& o = env_.observation(i);
  const int stop = static_cast<int>(o.candidates.size());
  if (t + 1 >= episode.path.size()) return stop;  // the STOP step keeps its zero row
  const auto& next = episode.path[t + 1];
  auto found = std::find_if(o.candidates.begin(), o.candidates.end(),
                            [&](const auto& c) { return c.viewpointId == next; });
  if (found == o.candidates.end())
    throw DataError(episode.instr_id, "route", "path[" + std::to_string(t + 1) + "]",
                    "viewpoint " + next + " is not a navigable candidate from " + o.viewpoint +
                        " (a route must follow the navigation graph)");
  const auto dim = static_cast<std::size_t>(env_.candidate_feature_dim());
  candidate_rows_.resize(o.candidates.size() * dim);
  env_.candidate_features(i, candidate_rows_.data(), /*with_stop=*/false);
  const auto k = static_cast<std::size_t>(found - o.candidates.begin());
  std::copy_n(candidate_rows_.data() + k * dim, dim, out);
  return static_cast<int>(k);
}

models::SpeakerRoute EnvDropSpeakerAgent::read_routes(
    const std::vector<const data::Episode*>& episodes) {
  env_.reset(episodes);
  const auto batch = static_cast<std::int64_t>(episodes.size());
  std::size_t longest = 1;
  for (const auto* ep : episodes) longest = std::max(longest, ep->path.size());
  const auto steps = static_cast<std::int64_t>(longest);
  const std::int64_t dim = env_.candidate_feature_dim(), views = geom::kViewCount;
  models::SpeakerRoute route;
  route.candidates = torch::zeros({batch, steps, dim}, torch::kFloat);
  route.views = torch::zeros({batch, steps, views, dim}, torch::kFloat);
  route.lengths = torch::empty({batch}, torch::kLong);
  float* candidates = route.candidates.data_ptr<float>();
  float* view_rows = route.views.data_ptr<float>();
  for (std::int64_t i = 0; i < batch; ++i)
    route.lengths[i] =
        static_cast<std::int64_t>(std::max<std::size_t>(1, episodes[i]->path.size()));
  for (std::int64_t t = 0; t < steps; ++t) {
    std::vector<int> chosen(episodes.size(), -1);
    for (std::int64_t i = 0; i < batch; ++i) {
      const auto agent = static_cast<std::size_t>(i);
      if (env_.ended(agent) || static_cast<std::size_t>(t) >= episodes[agent]->path.size())
        continue;
      env_.view_features(agent, view_rows + (i * steps + t) * views * dim);
      chosen[agent] = route_step(agent, *episodes[agent], static_cast<std::size_t>(t),
                                 candidates + (i * steps + t) * dim);
    }
    env_.step(chosen);
  }
  if (recipe_.zero_vision && env_.feature_dim() > 0) {  // keep the angle columns
    route.candidates.narrow(2, 0, env_.feature_dim()).zero_();
    route.views.narrow(3, 0, env_.feature_dim()).zero_();
  }
  route.candidates = route.candidates.to(device_);
  route.views = route.views.to(device_);
  return route;
}

StepLosses EnvDropSpeakerAgent::train_step(const std::vector<const data::Episode*>& episodes,
                                           bool diagnose) {
  model_->train();
  if (causal_) causal_->train();
  const auto route = read_routes(episodes);
  const auto encoded = model_->encoder->forward(route);
  const auto targets = padded_targets(episodes);
  // EnvDrop: cross-entropy averaged over the non-PAD target tokens.
  const auto ce = teacher_forced_ce(encoded, targets, torch::kMean);
  StepLosses out;
  out.total = ce;
  out.terms.emplace_back("ce", ce);
  out.stats["words"] = targets.ne(0).sum().item<std::int64_t>();
  out.stats["route_steps"] = route.lengths.sum().item<std::int64_t>();
  if (causal_) add_causal_term(route, encoded, ce, diagnose, out);
  return out;
}

std::optional<InstructionNll> EnvDropSpeakerAgent::instruction_nll(
    const std::vector<const data::Episode*>& episodes) {
  EvalScope eval_mode(*model_);
  const auto encoded = model_->encoder->forward(read_routes(episodes));
  const auto targets = padded_targets(episodes);
  const auto nll = teacher_forced_ce(encoded, targets, torch::kSum);
  return InstructionNll{nll.item<double>(),
                        targets.ne(workspace_.tokenizer->pad_id()).sum().item<std::int64_t>()};
}

// The decoder fed <BOS> + targets[:-1]: cross-entropy of the targets, PAD ignored.
torch::Tensor EnvDropSpeakerAgent::teacher_forced_ce(
    const models::EnvDropSpeakerEncoding& encoded, const torch::Tensor& targets,
    torch::nn::functional::CrossEntropyFuncOptions::reduction_t reduction) {
  const auto bos =
      torch::full({targets.size(0), 1}, workspace_.tokenizer->bos_id(), targets.options());
  const auto inputs = torch::cat({bos, targets.narrow(1, 0, targets.size(1) - 1)}, 1);
  const auto real = targets.ne(workspace_.tokenizer->pad_id());  // the LSTM skips PAD
  const auto logits = model_->decoder->forward(inputs, encoded, {}, {}, real).logits;
  return torch::nn::functional::cross_entropy(logits.reshape({-1, logits.size(2)}),
                                              targets.reshape({-1}),
                                              torch::nn::functional::CrossEntropyFuncOptions()
                                                  .ignore_index(workspace_.tokenizer->pad_id())
                                                  .reduction(reduction));
}

// f~_t, the move's candidate row -> f~_{t+1} for every move of the routes (not the STOP step).
void EnvDropSpeakerAgent::add_causal_term(const models::SpeakerRoute& route,
                                          const models::EnvDropSpeakerEncoding& encoded,
                                          const torch::Tensor& ce, bool diagnose, StepLosses& out) {
  models::CausalLoss causal(causal_);
  std::vector<torch::Tensor> representations;
  const auto lengths = route.lengths.to(device_);
  for (std::int64_t t = 0; t + 1 < encoded.attended.size(1); ++t) {
    const auto from = encoded.attended.select(1, t);
    const auto moved = lengths.gt(t + 1);
    causal.add(from, route.candidates.select(1, t), encoded.attended.select(1, t + 1), from, moved);
    representations.push_back(from.detach().index({moved}));
  }
  out.total = out.total + causal.weighted();
  out.terms.emplace_back("causal", causal.loss());
  add_causal_stats(causal, out.stats);
  if (diagnose && !representations.empty())
    add_causal_diagnostics(causal.weighted(), ce, all_parameters(), torch::cat(representations, 0),
                           recipe::to_string(recipe_.causal_attach), out.stats);
}

std::vector<eval::AgentResult> EnvDropSpeakerAgent::decode(const std::vector<const data::Episode*>&,
                                                           const DecodeOptions&) {
  throw DataError("--run", "envdrop_speaker", "agent.kind",
                  "a speaker writes instructions, it does not follow them: score it with "
                  "vln_eval --run RUN --split S (BLEU), not as a route");
}

std::vector<EmittedWords> EnvDropSpeakerAgent::generate(
    const std::vector<const data::Episode*>& episodes, const torch::Tensor& visual_mask) {
  EvalScope eval_mode(*model_);
  return greedy(model_->encoder->forward(read_routes(episodes), visual_mask));
}

// EnvDrop's infer_batch: from <BOS>, argmax over the words the rule allows, until every row
// chose <EOS> or kMaxDecode steps.
std::vector<EmittedWords> EnvDropSpeakerAgent::greedy(
    const models::EnvDropSpeakerEncoding& encoded) {
  const auto& tokenizer = *workspace_.tokenizer;
  const auto batch = encoded.context.size(0);
  auto words = torch::full({batch, 1}, tokenizer.bos_id(),
                           torch::TensorOptions().dtype(torch::kLong).device(device_));
  const auto forbidden = torch::tensor(decoding_.forbidden, torch::kLong).to(device_);
  std::vector<EmittedWords> out(static_cast<std::size_t>(batch));
  std::size_t finished = 0;
  torch::Tensor h, c;
  for (int l = 0; l < kMaxDecode && finished < out.size(); ++l) {
    auto step = model_->decoder->forward(words, encoded, h, c);
    h = step.h;
    c = step.c;
    auto logits = step.logits.select(1, 0);
    if (forbidden.numel() > 0)
      logits = logits.index_fill(1, forbidden, -std::numeric_limits<float>::infinity());
    words = logits.argmax(1).unsqueeze(1);
    auto cpu = words.to(torch::kCPU);
    auto w = cpu.accessor<std::int64_t, 2>();
    for (std::size_t i = 0; i < out.size(); ++i) {
      if (out[i].ended) continue;
      const auto word = w[static_cast<std::int64_t>(i)][0];
      if (word == tokenizer.eos_id()) {
        out[i].ended = true;
        ++finished;
      } else {
        out[i].ids.push_back(word);
      }
    }
  }
  return out;
}

std::vector<std::vector<std::string>> EnvDropSpeakerAgent::describe(
    const std::vector<const data::Episode*>& episodes, const DecodeOptions& options) {
  if (options.mode != "greedy")
    throw DataError(
        "--decode", options.mode, "decode",
        "EnvDrop's speaker decodes greedily (infer_batch), got \"" + options.mode + "\"");
  std::vector<std::vector<std::string>> out;
  for (const auto& row : generate(episodes)) out.push_back(instruction_tokens(row));
  return out;
}

std::vector<std::string> EnvDropSpeakerAgent::instruction_tokens(const EmittedWords& row) const {
  const auto ids = finish_instruction(row.ids, row.ended, decoding_);
  return workspace_.tokenizer->tokens(std::vector<int>(ids.begin(), ids.end()));
}

// EnvDrop's back-translation keeps an unfinished instruction (its last word replaced by <EOS>)
// and reads it up to the first <PAD>; the text is what the listener encodes.
std::string EnvDropSpeakerAgent::back_translated_text(const EmittedWords& row) const {
  const auto& tokenizer = *workspace_.tokenizer;
  std::vector<int> ids(row.ids.begin(), row.ids.end());
  const auto pad = std::find(ids.begin(), ids.end(), tokenizer.pad_id());
  if (pad != ids.end())
    ids.erase(pad, ids.end());
  else if (!row.ended && !ids.empty())
    ids.pop_back();
  return tokenizer.decode(ids);
}

// In chunks of the environment's capacity (recipe.batch_size); each chunk reads its rows of
// the mask over its own route length.
std::vector<std::string> EnvDropSpeakerAgent::back_translate(
    const std::vector<const data::Episode*>& episodes, const torch::Tensor& visual_mask) {
  std::vector<std::string> out;
  const auto chunk = static_cast<std::size_t>(recipe_.batch_size);
  for (std::size_t start = 0; start < episodes.size(); start += chunk) {
    const auto end = std::min(episodes.size(), start + chunk);
    const std::vector<const data::Episode*> part(
        episodes.begin() + static_cast<std::ptrdiff_t>(start),
        episodes.begin() + static_cast<std::ptrdiff_t>(end));
    std::size_t longest = 1;
    for (const auto* ep : part) longest = std::max(longest, ep->path.size());
    torch::Tensor mask;
    if (visual_mask.defined())
      mask =
          visual_mask
              .narrow(0, static_cast<std::int64_t>(start), static_cast<std::int64_t>(end - start))
              .narrow(1, 0, static_cast<std::int64_t>(longest));
    for (const auto& row : generate(part, mask)) out.push_back(back_translated_text(row));
  }
  return out;
}

std::vector<double> EnvDropSpeakerAgent::score_routes(
    const std::vector<const data::Episode*>& episodes) {
  EvalScope eval_mode(*model_);
  std::vector<double> out;
  const auto chunk = static_cast<std::size_t>(recipe_.batch_size);
  for (std::size_t start = 0; start < episodes.size(); start += chunk) {
    const std::vector<const data::Episode*> part(
        episodes.begin() + static_cast<std::ptrdiff_t>(start),
        episodes.begin() + static_cast<std::ptrdiff_t>(std::min(episodes.size(), start + chunk)));
    const auto targets = padded_targets(part);
    const auto bos =
        torch::full({targets.size(0), 1}, workspace_.tokenizer->bos_id(), targets.options());
    const auto inputs = torch::cat({bos, targets.narrow(1, 0, targets.size(1) - 1)}, 1);
    const auto encoded = model_->encoder->forward(read_routes(part));
    const auto real = targets.ne(0);  // the LSTM skips PAD
    const auto log_p =
        torch::log_softmax(model_->decoder->forward(inputs, encoded, {}, {}, real).logits, 2)
            .gather(2, targets.unsqueeze(2))
            .squeeze(2) *
        real.to(torch::kFloat);
    auto sums = log_p.sum(1).to(torch::kCPU, torch::kDouble);
    for (std::int64_t i = 0; i < sums.size(0); ++i) out.push_back(sums[i].item<double>());
  }
  return out;
}

std::vector<NamedModule> EnvDropSpeakerAgent::modules() {
  std::vector<NamedModule> out = {{"model", model_.get()}};
  if (causal_) out.push_back({"causal", causal_.get()});
  return out;
}

std::vector<NamedOptimizer> EnvDropSpeakerAgent::optimizers() {
  return {{"optimizer", optimizer_.get()}};
}

nlohmann::json EnvDropSpeakerAgent::signature() const {
  const auto& config = model_->config();
  nlohmann::json s = workspace_.data_signature();
  s["agent"] = kind();
  s["model"] = {{"word_embedding", config.word_embedding},
                {"hidden", config.hidden},
                {"row_dim", config.row_dim()}};
  s["causal"] = {{"enabled", recipe_.causal},
                 {"attach", recipe_.causal ? recipe::to_string(recipe_.causal_attach) : ""}};
  return s;
}

}  // namespace vln::agents
