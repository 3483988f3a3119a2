#include "vln/agents/envdrop/envdrop_agent.hpp"

#include <algorithm>
#include <limits>

#include "vln/agents/causal_stats.hpp"
#include "vln/agents/envdrop/a2c.hpp"
#include "vln/agents/envdrop/envdrop_beam.hpp"
#include "vln/agents/envdrop/envdrop_speaker_agent.hpp"
#include "vln/agents/eval_scope.hpp"
#include "vln/agents/registry.hpp"
#include "vln/agents/speaker_decoding.hpp"
#include "vln/core/error.hpp"
#include "vln/geom/angles.hpp"

namespace vln::agents {

namespace {

constexpr std::int64_t kIgnoreTarget = -1;  // CE ignore_index for agents that ended

models::EnvDropConfig network_config(const Workspace& workspace) {
  const Recipe& recipe = workspace.recipe;
  models::EnvDropConfig config;
  config.vocab_size = workspace.tokenizer->vocab_size();
  config.word_embedding = recipe.word_embedding;
  config.hidden = recipe.hidden;
  config.action_embedding = recipe.action_embedding;
  config.angle_dim = sim::kAngleFeatureSize;
  config.feature_dim = workspace.feature_dim();
  config.dropout = recipe.dropout;
  config.feature_dropout = recipe.feature_dropout;
  config.subout = recipe::to_string(recipe.subout);
  config.visual_projection = recipe.visual_projection;
  return config;
}

// attended_view / visual_projection: h_a = a~_t (action_embedding); candidate: h_a = g_{t,a_t}
// (a candidate row). h_v and the target are the attended row, projected or not.
models::CausalModule causal_module(const Recipe& recipe, const models::EnvDropConfig& config,
                                   torch::Device device) {
  const int action_dim = recipe.causal_attach == recipe::CausalAttachment::kCandidate
                             ? config.read_dim()
                             : config.action_embedding;
  return learned_target_module(recipe, config.read_dim(), action_dim, device);
}

// EnvDrop's criterion: CE summed over the batch (size_average False), ended agents ignored.
torch::Tensor summed_cross_entropy(const torch::Tensor& logits, const std::vector<int>& teacher,
                                   torch::Device device) {
  std::vector<std::int64_t> targets(teacher.begin(), teacher.end());  // -1 = ended, ignored
  return torch::nn::functional::cross_entropy(logits,
                                              torch::tensor(targets, torch::kLong).to(device),
                                              torch::nn::functional::CrossEntropyFuncOptions()
                                                  .ignore_index(kIgnoreTarget)
                                                  .reduction(torch::kSum));
}

std::vector<eval::AgentResult> trajectories(const sim::PanoramicEnv& env,
                                            const std::vector<const data::Episode*>& episodes) {
  std::vector<eval::AgentResult> results(episodes.size());
  for (std::size_t i = 0; i < episodes.size(); ++i) {
    results[i].instr_id = episodes[i]->instr_id;
    results[i].trajectory = env.trajectory(i);
  }
  return results;
}

torch::Tensor sum_of(const std::vector<torch::Tensor>& terms, torch::Device device) {
  auto total = torch::zeros({}, torch::TensorOptions().device(device));
  for (const auto& t : terms) total = total + t;
  return total;
}

// The decoder's feature dropout switched off for the guard's lifetime (an environmental-dropout
// rollout is masked instead, digest 6.5), its probability restored after.
class FeatureDropoutOff {
 public:
  explicit FeatureDropoutOff(torch::nn::Module& decoder) {
    for (const auto& child : decoder.named_children())
      if (child.key() == "feature_dropout")
        dropout_ = std::dynamic_pointer_cast<torch::nn::DropoutImpl>(child.value());
    VLN_CHECK(dropout_, "the EnvDrop decoder has no feature_dropout module");
    p_ = dropout_->options.p();
    dropout_->options.p(0.0);
  }
  ~FeatureDropoutOff() { dropout_->options.p(p_); }
  FeatureDropoutOff(const FeatureDropoutOff&) = delete;
  FeatureDropoutOff& operator=(const FeatureDropoutOff&) = delete;

 private:
  std::shared_ptr<torch::nn::DropoutImpl> dropout_;
  double p_ = 0;
};

}  // namespace

// ---- Per-step records -----------------------------------------------------------------------

// What the reward needs to know of the agents before the step moves them.
struct EnvDropAgent::StepChoices {
  std::vector<int> chosen;            // candidate per agent (== candidate count: STOP; -1 ended)
  std::vector<int> candidate_counts;  // before the move
  std::vector<double> distance_before;
  std::vector<bool> ended_before;
};

EnvDropAgent::StepChoices EnvDropAgent::before_step(const sim::PanoramicEnv& env,
                                                    const std::vector<int>& teacher,
                                                    std::vector<int> chosen) {
  StepChoices out;
  out.chosen = std::move(chosen);
  for (std::size_t i = 0; i < out.chosen.size(); ++i) {
    out.candidate_counts.push_back(static_cast<int>(env.observation(i).candidates.size()));
    out.distance_before.push_back(env.observation(i).distance_to_goal);
    out.ended_before.push_back(teacher[i] == -1);
  }
  return out;
}

struct EnvDropAgent::RlRecord {
  std::vector<torch::Tensor> log_probs, entropies, values;  // per step [B]
  std::vector<std::vector<double>> rewards, masks;          // per step, per agent
  std::int64_t successes = 0;                               // STOPs rewarded +2
};

// The module's transitions: f~_t and h_a,t of the movers of step t, added once f~_{t+1} exists.
struct EnvDropAgent::CausalTracker {
  models::CausalLoss* loss = nullptr;
  bool candidate_action = false;  // causal.attach candidate
  torch::Tensor from, chosen_candidate, moved;
  std::vector<torch::Tensor> representations;

  void observe(const models::EnvDropStep& step) {
    if (!loss || !from.defined()) return;
    const auto& action = candidate_action ? chosen_candidate : step.action_embedding;
    loss->add(from, action, step.attended, from, moved);
    representations.push_back(from.detach().index({moved}));
  }
  void remember(const models::EnvDropStep& step, const std::vector<int>& chosen,
                const std::vector<int>& candidate_counts, torch::Device device) {
    if (!loss) return;
    std::vector<std::int64_t> moves(chosen.size()), rows(chosen.size());
    for (std::size_t i = 0; i < chosen.size(); ++i) {
      moves[i] = chosen[i] >= 0 && chosen[i] < candidate_counts[i];
      rows[i] = std::max(chosen[i], 0);
    }
    moved = torch::tensor(moves, torch::kLong).to(device, torch::kBool);
    from = step.attended;
    auto index = torch::tensor(rows, torch::kLong).to(device);
    chosen_candidate =
        step.candidates.index({torch::arange(step.candidates.size(0), index.options()), index});
  }
};

// ---- Construction ---------------------------------------------------------------------------

EnvDropAgent::EnvDropAgent(const Workspace& workspace, torch::Device device)
    : workspace_(workspace),
      recipe_(workspace.recipe),
      device_(device),
      env_(std::make_shared<const sim::PanoramaCache>(workspace.nav_cache),
           workspace.features.get(), static_cast<std::size_t>(workspace.recipe.batch_size)) {
  check_recipe(workspace.recipe, kind());  // the registration table's combinations
  require_start_token(recipe_, *workspace.tokenizer, kind());  // [BOS] + words + [EOS]
  const auto config = network_config(workspace);
  torch::manual_seed(recipe_.seed);
  model_ = models::EnvDropListener(config);
  causal_ = causal_module(recipe_, config, device_);
  model_->to(device_);
  encoder_optimizer_ = make_optimizer(recipe_, model_->encoder->parameters());
  decoder_optimizer_ = make_optimizer(recipe_, model_->decoder->parameters());
  critic_optimizer_ = make_optimizer(recipe_, model_->critic->parameters());
  if (causal_) causal_optimizer_ = make_optimizer(recipe_, causal_->parameters());
}

int EnvDropAgent::batches_per_step() const {
  return recipe_.feedback == recipe::Feedback::kSample ? 2 : 1;
}

std::vector<torch::Tensor> EnvDropAgent::all_parameters() {
  auto params = model_->parameters();
  if (causal_)
    for (const auto& p : causal_->parameters()) params.push_back(p);
  return params;
}

std::vector<NamedModule> EnvDropAgent::modules() {
  std::vector<NamedModule> out = {{"model", model_.get()}};
  if (causal_) out.push_back({"causal", causal_.get()});
  return out;
}

std::vector<NamedOptimizer> EnvDropAgent::optimizers() {
  std::vector<NamedOptimizer> out = {{"encoder", encoder_optimizer_.get()},
                                     {"decoder", decoder_optimizer_.get()},
                                     {"critic", critic_optimizer_.get()}};
  if (causal_optimizer_) out.push_back({"causal", causal_optimizer_.get()});
  return out;
}

std::vector<std::vector<torch::Tensor>> EnvDropAgent::gradient_clip_groups() {
  return {model_->encoder->parameters(), model_->decoder->parameters()};  // as EnvDrop clips
}

nlohmann::json EnvDropAgent::signature() const {
  const auto& config = model_->config();
  nlohmann::json s = workspace_.data_signature();
  s["agent"] = kind();
  s["model"] = {{"word_embedding", config.word_embedding},
                {"hidden", config.hidden},
                {"action_embedding", config.action_embedding},
                {"row_dim", config.row_dim()},
                {"subout", config.subout}};
  if (config.visual_projection > 0) s["model"]["visual_projection"] = config.visual_projection;
  s["causal"] = {{"enabled", recipe_.causal},
                 {"attach", recipe_.causal ? recipe::to_string(recipe_.causal_attach) : ""}};
  return s;
}

std::vector<std::int64_t> EnvDropAgent::encode(const std::string& instruction) const {
  const auto& tokenizer = *workspace_.tokenizer;
  std::vector<std::int64_t> out = {tokenizer.bos_id()};
  for (int id : tokenizer.encode(recipe_.empty_instruction ? "" : instruction)) out.push_back(id);
  out.push_back(tokenizer.eos_id());
  const auto cap = static_cast<std::size_t>(std::max(recipe_.max_instruction_length, 2));
  if (out.size() > cap) {
    out.resize(cap);
    out.back() = tokenizer.eos_id();
  }
  return out;
}

// ---- Training and decoding ------------------------------------------------------------------

StepLosses EnvDropAgent::train_step(const std::vector<const data::Episode*>& episodes,
                                    bool diagnose) {
  VLN_CHECK(!episodes.empty(), "empty training batch");
  set_training(true);
  const bool reinforce = recipe_.feedback == recipe::Feedback::kSample;
  // `sample`: the first half is the IL batch, the second "the next batch" of the RL rollout
  // (the trainer hands batch_size x 2 episodes); a single episode serves both.
  const std::size_t half = reinforce ? (episodes.size() + 1) / 2 : episodes.size();
  const std::vector<const data::Episode*> il_batch(episodes.begin(), episodes.begin() + half);
  std::vector<const data::Episode*> rl_batch(episodes.begin() + half, episodes.end());
  if (rl_batch.empty()) rl_batch = il_batch;

  std::unique_ptr<models::CausalLoss> causal;
  if (causal_) causal = std::make_unique<models::CausalLoss>(causal_);
  StepLosses out;
  auto il = rollout(env_, il_batch, recipe::Feedback::kTeacher, causal.get());
  const double il_weight = !reinforce          ? 1.0
                           : back_translation_ ? back_translation_->real_ml_weight
                                               : recipe_.ml_weight;
  auto il_term = il.ml_loss * (il_weight / static_cast<double>(il_batch.size()));
  out.terms.emplace_back("il", il_term);
  out.stats["steps"] = il.steps;
  out.stats["decisions"] = il.decisions;
  std::vector<torch::Tensor> policy_terms = {il_term};
  std::vector<torch::Tensor> representations = {il.representation};
  if (reinforce) {
    auto rl = rollout(env_, rl_batch, recipe::Feedback::kSample, causal.get());
    out.terms.emplace_back("rl", rl.rl_loss);
    policy_terms.push_back(rl.rl_loss);
    representations.push_back(rl.representation);
    out.stats["rl_steps"] = rl.steps;
    for (const auto& [key, value] : rl.rl_stats.items()) out.stats[key] = value;
  }
  if (back_translation_)
    add_back_translation(episodes.size(), causal.get(), policy_terms, representations, out);
  out.total = sum_of(policy_terms, device_);
  const int rollouts = (reinforce ? 2 : 1) * (back_translation_ ? 2 : 1);
  if (causal) add_causal_term(*causal, rollouts, out.total, representations, diagnose, out);
  return out;
}

void EnvDropAgent::set_back_translation(BackTranslation back_translation) {
  if (workspace_.feature_dim() == 0)
    throw recipe_error(recipe_, "back_translation.speaker_run",
                       "environmental dropout masks the visual features: set data.features");
  if (back_translation.paths.empty())
    throw recipe_error(recipe_, "data.augmentation", "back-translation needs augmentation paths");
  VLN_CHECK(back_translation.speaker, "back-translation without a speaker");
  back_translation_ = std::move(back_translation);
}

// The reference's augmented half of an iteration: as many random augmentation paths as real
// episodes, the same rollouts (teacher-forced, + sampled with `sample`), each its own mask.
void EnvDropAgent::add_back_translation(std::size_t count, models::CausalLoss* causal,
                                        std::vector<torch::Tensor>& policy_terms,
                                        std::vector<torch::Tensor>& representations,
                                        StepLosses& out) {
  const auto& paths = back_translation_->paths;
  auto drawn = torch::randint(static_cast<std::int64_t>(paths.size()),
                              {static_cast<std::int64_t>(count)}, torch::kLong);
  std::vector<const data::Episode*> batch;
  for (std::int64_t i = 0; i < drawn.size(0); ++i)
    batch.push_back(&paths[static_cast<std::size_t>(drawn[i].item<std::int64_t>())]);
  const bool reinforce = recipe_.feedback == recipe::Feedback::kSample;
  const std::size_t half = reinforce ? (batch.size() + 1) / 2 : batch.size();
  const std::vector<const data::Episode*> il_batch(batch.begin(), batch.begin() + half);
  std::vector<const data::Episode*> rl_batch(batch.begin() + half, batch.end());
  if (rl_batch.empty()) rl_batch = il_batch;
  auto il = back_translated_rollout(il_batch, recipe::Feedback::kTeacher, causal);
  auto il_term =
      il.ml_loss * (back_translation_->augmented_ml_weight / static_cast<double>(il_batch.size()));
  out.terms.emplace_back("bt_il", il_term);
  policy_terms.push_back(il_term);
  representations.push_back(il.representation);
  if (!reinforce) return;
  auto rl = back_translated_rollout(rl_batch, recipe::Feedback::kSample, causal);
  out.terms.emplace_back("bt_rl", rl.rl_loss);
  policy_terms.push_back(rl.rl_loss);
  representations.push_back(rl.representation);
  out.stats["bt_rl_success_rate"] = rl.rl_stats.value("rl_success_rate", 0.0);
}

EnvDropRollout EnvDropAgent::back_translated_rollout(const std::vector<const data::Episode*>& paths,
                                                     recipe::Feedback feedback,
                                                     models::CausalLoss* causal) {
  // A seed per rollout from the iteration's generator: resuming replays the same masks.
  const auto seed = static_cast<std::uint64_t>(
      torch::randint(std::numeric_limits<std::int64_t>::max(), {1}, torch::kLong)
          .item<std::int64_t>());
  EnvironmentDropout dropout(workspace_.feature_dim(), recipe_.feature_dropout,
                             back_translation_->scope, seed);
  auto& speaker = *back_translation_->speaker;
  const auto texts = speaker.back_translate(paths, route_masks(dropout, paths).to(device_));
  std::vector<data::Episode> written;
  written.reserve(paths.size());
  for (std::size_t i = 0; i < paths.size(); ++i) {
    written.push_back(*paths[i]);
    written.back().instruction = texts[i];
  }
  std::vector<const data::Episode*> episodes;
  for (const auto& e : written) episodes.push_back(&e);
  FeatureDropoutOff no_feature_dropout(*model_->decoder);
  environment_dropout_ = &dropout;
  auto out = rollout(env_, episodes, feedback, causal);
  environment_dropout_ = nullptr;
  return out;
}

void EnvDropAgent::add_causal_term(models::CausalLoss& causal, int rollouts,
                                   const torch::Tensor& policy_loss,
                                   const std::vector<torch::Tensor>& representations, bool diagnose,
                                   StepLosses& out) {
  // Averaged over the rollouts so that causal.alpha weighs one rollout's worth in either mode.
  auto term = causal.loss().to(device_) / static_cast<double>(rollouts);
  auto weighted = term * recipe_.causal_alpha;
  out.total = out.total + weighted;
  out.terms.emplace_back("causal", term);
  add_causal_stats(causal, out.stats);
  if (!diagnose) return;
  std::vector<torch::Tensor> rows;
  for (const auto& r : representations)
    if (r.defined()) rows.push_back(r);
  const auto representation = rows.empty() ? torch::Tensor() : torch::cat(rows, 0);
  add_causal_diagnostics(weighted, policy_loss, all_parameters(), representation,
                         recipe::to_string(recipe_.causal_attach), out.stats);
}

std::vector<std::vector<RouteCandidate>> EnvDropAgent::propose_routes(
    const std::vector<const data::Episode*>& episodes, const DecodeOptions& search) {
  if (search.mode != "beam")
    throw DataError("--search", search.mode, "--search",
                    "EnvDrop's listener proposes candidates with beam search only");
  EvalScope eval_mode(*model_);
  EnvDropBeamOptions options;
  options.beam_size = search.beam_size;
  options.max_steps = recipe_.max_episode_len;
  std::vector<std::vector<RouteCandidate>> out;
  const auto found = envdrop_beam_search(*this, workspace_, episodes, options);
  for (std::size_t i = 0; i < found.size(); ++i) {
    auto& routes = out.emplace_back();
    for (const auto& r : found[i]) {
      RouteCandidate c;
      c.score = r.log_prob;
      for (const auto& point : r.result.trajectory)
        if (c.route.empty() || c.route.back() != point.viewpoint)
          c.route.push_back(point.viewpoint);
      c.start_heading = episodes[i]->heading;
      c.trajectory = c.physical_ending = r.result.trajectory;  // no tree: the route itself
      routes.push_back(std::move(c));
    }
  }
  return out;
}

// The best completed route of the beam search (envdrop_beam.hpp) per episode.
std::vector<eval::AgentResult> EnvDropAgent::beam_decode(
    const std::vector<const data::Episode*>& episodes, const DecodeOptions& options) {
  if (options.beam_size < 1)
    throw DataError("--beam", std::to_string(options.beam_size), "beam", "expected >= 1");
  EvalScope eval_mode(*model_);
  EnvDropBeamOptions search;
  search.beam_size = options.beam_size;
  search.mask_visited = options.mode == "beam_submit";
  search.max_steps = recipe_.max_episode_len;
  std::vector<eval::AgentResult> out;
  for (auto& routes : envdrop_beam_search(*this, workspace_, episodes, search))
    out.push_back(std::move(routes.front().result));
  return out;
}

std::vector<eval::AgentResult> EnvDropAgent::decode(
    const std::vector<const data::Episode*>& episodes, const DecodeOptions& options) {
  if (options.mode == "beam" || options.mode == "beam_submit")
    return beam_decode(episodes, options);
  if (options.mode != "greedy")
    throw DataError("--decode", options.mode, "decode",
                    "the envdrop listener decodes with greedy, beam or beam_submit, got \"" +
                        options.mode + "\"");
  EvalScope eval_mode(*model_);
  std::vector<eval::AgentResult> results;
  rollout(env_, episodes, recipe::Feedback::kArgmax, nullptr, &results);
  return results;
}

// ---- Rollout --------------------------------------------------------------------------------

models::EncoderOutput EnvDropAgent::encode_batch(
    const std::vector<const data::Episode*>& episodes) {
  std::vector<std::vector<std::int64_t>> sequences;
  sequences.reserve(episodes.size());
  for (const auto* ep : episodes) sequences.push_back(encode(ep->instruction));
  auto [tokens, lengths] = models::pad_tokens(sequences);
  return model_->encoder->forward(tokens.to(device_), lengths);
}

EnvDropAgent::StepInputs EnvDropAgent::step_inputs(const sim::PanoramicEnv& env) const {
  const auto batch = static_cast<std::int64_t>(env.size());
  const std::int64_t rows = env.candidate_feature_dim(), views = geom::kViewCount;
  std::int64_t most = 1;
  for (std::size_t i = 0; i < env.size(); ++i)
    most = std::max(most, static_cast<std::int64_t>(env.observation(i).candidates.size()) + 1);
  StepInputs in;
  in.angle = torch::empty({batch, sim::kAngleFeatureSize}, torch::kFloat);
  in.views = torch::empty({batch, views, rows}, torch::kFloat);
  in.candidates = torch::zeros({batch, most, rows}, torch::kFloat);
  in.padding = torch::ones({batch, most}, torch::kBool);
  auto pad = in.padding.accessor<bool, 2>();
  for (std::int64_t i = 0; i < batch; ++i) {
    const auto agent = static_cast<std::size_t>(i);
    const auto& o = env.observation(agent);
    sim::angle_feature(o.heading, o.elevation, in.angle.data_ptr<float>() + i * in.angle.size(1));
    env.view_features(agent, in.views.data_ptr<float>() + i * views * rows);
    env.candidate_features(agent, in.candidates.data_ptr<float>() + i * most * rows);
    for (std::size_t k = 0; k <= o.candidates.size(); ++k)
      pad[i][static_cast<std::int64_t>(k)] = false;
  }
  if (recipe_.zero_vision && env.feature_dim() > 0) {  // keep the angles, drop the view
    in.views.narrow(2, 0, env.feature_dim()).zero_();
    in.candidates.narrow(2, 0, env.feature_dim()).zero_();
  }
  if (environment_dropout_ && env.feature_dim() > 0) {  // one mask per agent's place, all rows
    std::vector<std::pair<std::string, std::string>> places;
    for (std::size_t i = 0; i < env.size(); ++i)
      places.emplace_back(env.observation(i).scan, env.observation(i).viewpoint);
    in.environment_mask = environment_dropout_->masks(places);  // [B, F]
    in.views.narrow(2, 0, env.feature_dim()).mul_(in.environment_mask.unsqueeze(1));
    in.candidates.narrow(2, 0, env.feature_dim()).mul_(in.environment_mask.unsqueeze(1));
  }
  in.angle = in.angle.to(device_);
  in.views = in.views.to(device_);
  in.candidates = in.candidates.to(device_);
  in.padding = in.padding.to(device_);
  return in;
}

std::vector<int> EnvDropAgent::choose(const torch::Tensor& logits, const std::vector<int>& teacher,
                                      recipe::Feedback feedback) const {
  if (feedback == recipe::Feedback::kTeacher) return teacher;
  torch::Tensor picked = feedback == recipe::Feedback::kSample
                             ? torch::multinomial(torch::softmax(logits.detach(), 1), 1).squeeze(1)
                             : logits.detach().argmax(1);
  picked = picked.to(torch::kCPU, torch::kLong);
  auto row = picked.accessor<std::int64_t, 1>();
  std::vector<int> out(teacher.size(), -1);  // ended agents stay put (EnvDrop's forced STOP)
  for (std::size_t i = 0; i < out.size(); ++i)
    if (teacher[i] != -1) out[i] = static_cast<int>(row[static_cast<std::int64_t>(i)]);
  return out;
}

void EnvDropAgent::record_rl_step(RlRecord& rl, const models::EnvDropStep& step,
                                  const torch::Tensor& padding, const StepChoices& choices,
                                  const sim::PanoramicEnv& env) {
  const auto& chosen = choices.chosen;
  auto log_probs = torch::log_softmax(step.logits, 1);
  // Padded candidates have probability 0 and log-probability -inf: 0 * -inf would be NaN.
  auto safe_log_probs = log_probs.masked_fill(padding, 0.0);
  rl.entropies.push_back(-(torch::softmax(step.logits, 1) * safe_log_probs).sum(1));
  std::vector<std::int64_t> rows(chosen.size());
  std::vector<envdrop::Transition> transitions(chosen.size());
  for (std::size_t i = 0; i < chosen.size(); ++i) {
    rows[i] = std::max(chosen[i], 0);  // ended agents: any valid row, masked out below
    auto& t = transitions[i];
    t.ended_before = choices.ended_before[i];
    t.stopped = chosen[i] == choices.candidate_counts[i];
    t.distance_before = choices.distance_before[i];
    t.distance_after = env.observation(i).distance_to_goal;
  }
  auto index = torch::tensor(rows, torch::kLong).to(device_).unsqueeze(1);
  rl.log_probs.push_back(safe_log_probs.gather(1, index).squeeze(1));
  rl.values.push_back(model_->critic->forward(step.h));
  auto rewards = envdrop::step_rewards(transitions);
  for (std::size_t i = 0; i < chosen.size(); ++i)
    rl.successes += rewards.mask[i] > 0 && transitions[i].stopped && rewards.reward[i] > 0;
  rl.rewards.push_back(std::move(rewards.reward));
  rl.masks.push_back(std::move(rewards.mask));
}

std::vector<double> EnvDropAgent::bootstrap_values(const sim::PanoramicEnv& env,
                                                   const torch::Tensor& h_tilde,
                                                   const torch::Tensor& c,
                                                   const models::EncoderOutput& encoded) {
  std::vector<double> out(env.size(), 0.0);
  bool running = false;
  for (std::size_t i = 0; i < env.size(); ++i) running = running || !env.ended(i);
  if (!running) return out;
  torch::NoGradGuard no_grad;
  const StepInputs in = step_inputs(env);
  auto step =
      model_->decoder->forward(in.angle, in.views, in.candidates, in.padding, h_tilde, c, encoded);
  auto values = model_->critic->forward(step.h).to(torch::kCPU, torch::kDouble);
  auto v = values.accessor<double, 1>();
  for (std::size_t i = 0; i < out.size(); ++i)
    if (!env.ended(i)) out[i] = v[static_cast<std::int64_t>(i)];
  return out;
}

torch::Tensor EnvDropAgent::a2c_loss(const RlRecord& rl, const std::vector<double>& bootstrap,
                                     nlohmann::json& stats) const {
  const auto returns = envdrop::discounted_returns(rl.rewards, bootstrap);
  std::vector<std::vector<double>> values;
  for (const auto& v : rl.values) {
    auto cpu = v.detach().to(torch::kCPU, torch::kDouble).contiguous();
    values.emplace_back(cpu.data_ptr<double>(), cpu.data_ptr<double>() + cpu.numel());
  }
  const auto advantages = envdrop::advantages(returns, values);
  auto options = torch::TensorOptions().dtype(torch::kFloat).device(device_);
  auto as_tensor = [&options](const std::vector<double>& v) {
    return torch::tensor(v, torch::kDouble).to(options);
  };
  auto policy = torch::zeros({}, options), value = torch::zeros({}, options),
       entropy = torch::zeros({}, options);
  double total_mask = 0, reward_sum = 0;
  for (std::size_t t = 0; t < rl.rewards.size(); ++t) {
    auto mask = as_tensor(rl.masks[t]);
    policy = policy + (-rl.log_probs[t] * as_tensor(advantages[t]) * mask).sum();
    value = value + ((as_tensor(returns[t]) - rl.values[t]).pow(2) * mask).sum();
    entropy = entropy + (rl.entropies[t] * mask).sum();
    for (std::size_t b = 0; b < rl.masks[t].size(); ++b) {
      total_mask += rl.masks[t][b];
      reward_sum += rl.rewards[t][b];
    }
  }
  const double norm = std::max(total_mask, 1.0);  // --normalize total
  const auto episodes = bootstrap.size();
  stats["rl_policy"] = policy.item<double>() / norm;
  stats["rl_value"] = value.item<double>() / norm;
  stats["rl_entropy"] = entropy.item<double>() / norm;
  stats["rl_reward_per_episode"] = reward_sum / static_cast<double>(episodes);
  stats["rl_success_rate"] = static_cast<double>(rl.successes) / static_cast<double>(episodes);
  return (policy + envdrop::kValueCoefficient * value - envdrop::kEntropyCoefficient * entropy) /
         norm;
}

EnvDropRollout EnvDropAgent::rollout(sim::PanoramicEnv& env,
                                     const std::vector<const data::Episode*>& episodes,
                                     recipe::Feedback feedback, models::CausalLoss* causal,
                                     std::vector<eval::AgentResult>* results) {
  auto encoded = encode_batch(episodes);
  auto h_tilde = encoded.h0, c = encoded.c0;  // EnvDrop: the encoder's h0 serves as h~_0
  env.reset(episodes);

  EnvDropRollout out;
  auto zero = torch::zeros({}, torch::TensorOptions().device(device_));
  out.ml_loss = out.rl_loss = zero;
  CausalTracker tracker;
  tracker.loss = causal;
  tracker.candidate_action = recipe_.causal_attach == recipe::CausalAttachment::kCandidate;
  RlRecord rl;
  for (int t = 0; t < recipe_.max_episode_len; ++t) {
    const std::vector<int> teacher = env.teacher_choices();
    if (std::all_of(teacher.begin(), teacher.end(), [](int a) { return a == -1; })) break;
    const StepInputs in = step_inputs(env);
    if (in.environment_mask.defined()) out.environment_masks.push_back(in.environment_mask);
    auto step = model_->decoder->forward(in.angle, in.views, in.candidates, in.padding, h_tilde, c,
                                         encoded);
    h_tilde = step.h_tilde;
    c = step.c;
    tracker.observe(step);
    if (feedback == recipe::Feedback::kTeacher)
      out.ml_loss = out.ml_loss + summed_cross_entropy(step.logits, teacher, device_);
    const StepChoices choices = before_step(env, teacher, choose(step.logits, teacher, feedback));
    for (int a : choices.chosen) out.decisions += a != -1;
    tracker.remember(step, choices.chosen, choices.candidate_counts, device_);
    env.step(choices.chosen);
    if (feedback == recipe::Feedback::kSample) record_rl_step(rl, step, in.padding, choices, env);
    out.steps = t + 1;
  }
  if (feedback == recipe::Feedback::kSample)
    out.rl_loss = a2c_loss(rl, bootstrap_values(env, h_tilde, c, encoded), out.rl_stats);
  if (!tracker.representations.empty()) out.representation = torch::cat(tracker.representations, 0);
  if (results) *results = trajectories(env, episodes);
  return out;
}

}  // namespace vln::agents
