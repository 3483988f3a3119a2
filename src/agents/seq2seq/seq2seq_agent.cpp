#include "vln/agents/seq2seq/seq2seq_agent.hpp"

#include <algorithm>
#include <cstring>

#include "vln/agents/causal_stats.hpp"
#include "vln/agents/eval_scope.hpp"
#include "vln/agents/registry.hpp"
#include "vln/core/error.hpp"
#include "vln/core/log.hpp"
#include "vln/data/tokenizer.hpp"

namespace vln::agents {

namespace {
// The Seq2Seq model's attachments (the registration table admits no other for seq2seq).
models::CausalAttachment model_attachment(recipe::CausalAttachment attach) {
  switch (attach) {
    case recipe::CausalAttachment::kVisualProjection:
      return models::CausalAttachment::kVisualProjection;
    case recipe::CausalAttachment::kAttendedContext:
      return models::CausalAttachment::kAttendedContext;
    default: return models::CausalAttachment::kInputFeature;
  }
}
}  // namespace

Seq2SeqAgent::Seq2SeqAgent(const Workspace& workspace, torch::Device device)
    : workspace_(workspace),
      recipe_(workspace.recipe),
      feature_dim_(workspace.feature_dim()),
      device_(device),
      env_(workspace.nav_cache, workspace.features.get(),
           static_cast<std::size_t>(workspace.recipe.batch_size)) {
  check_recipe(workspace.recipe, kind());  // the registration table's combinations
  models::Seq2SeqConfig config;
  config.vocab_size = workspace.tokenizer->vocab_size();
  config.word_embedding = recipe_.word_embedding;
  config.action_embedding = recipe_.action_embedding;
  config.hidden = recipe_.hidden;
  config.feature_dim = feature_dim_;
  config.dropout = recipe_.dropout;
  config.visual_projection = recipe_.visual_projection;
  config.causal = recipe_.causal;
  config.causal_alpha = recipe_.causal_alpha;
  config.causal_attach = model_attachment(recipe_.causal_attach);
  config.causal_detach_target = recipe_.causal_target == recipe::CausalTarget::kDetached;
  torch::manual_seed(recipe_.seed);
  model_ = models::Seq2SeqModel(config);
  // A fixed target (the view feature) is standardised with the train split's statistics; they
  // are buffers of the module, so a checkpoint carries them.
  if (model_->causal && config.causal_attach != models::CausalAttachment::kVisualProjection) {
    auto [mean, std] = workspace.train_feature_statistics();
    model_->causal->set_target_statistics(torch::tensor(mean), torch::tensor(std));
  }
  model_->to(device_);
  optimizer_ = make_optimizer(recipe_, model_->parameters());
}

StepLosses Seq2SeqAgent::train_step(const std::vector<const data::Episode*>& episodes,
                                    bool diagnose) {
  model_->train();
  auto losses = rollout(env_, episodes, recipe_.feedback, /*train=*/true, nullptr, diagnose);
  StepLosses out;
  out.total = losses.total;
  out.terms.emplace_back("il", losses.il);
  out.stats["steps"] = losses.steps;
  if (!model_->causal) return out;
  out.terms.emplace_back("causal", losses.causal);
  out.stats.update(losses.causal_stats);
  if (diagnose)
    add_causal_diagnostics(losses.causal * recipe_.causal_alpha, losses.il, model_->parameters(),
                           losses.representation, recipe::to_string(recipe_.causal_attach),
                           out.stats);
  return out;
}

std::vector<eval::AgentResult> Seq2SeqAgent::decode(
    const std::vector<const data::Episode*>& episodes, const DecodeOptions& options) {
  if (options.mode != "greedy")
    throw DataError("--decode", options.mode, "decode",
                    "the seq2seq agent decodes greedily only (the reference has no beam search)");
  return decode_greedy(env_, episodes);
}

std::vector<NamedModule> Seq2SeqAgent::modules() {
  return {{"model", model_.get()}};
}

std::vector<NamedOptimizer> Seq2SeqAgent::optimizers() {
  return {{"optimizer", optimizer_.get()}};
}

nlohmann::json Seq2SeqAgent::signature() const {
  nlohmann::json s = workspace_.data_signature();
  s["agent"] = kind();
  s["model"] = {{"word_embedding", recipe_.word_embedding},
                {"action_embedding", recipe_.action_embedding},
                {"hidden", recipe_.hidden},
                {"visual_projection", recipe_.visual_projection}};
  s["causal"] = {{"enabled", recipe_.causal},
                 {"attach", recipe_.causal ? recipe::to_string(recipe_.causal_attach) : ""}};
  return s;
}

std::vector<std::int64_t> Seq2SeqAgent::encode(const std::string& instruction) const {
  return data::encode_seq2seq(*workspace_.tokenizer, recipe_.empty_instruction ? "" : instruction,
                              recipe_.max_instruction_length);
}

torch::Tensor Seq2SeqAgent::features(const sim::LowLevelEnv& env) const {
  if (feature_dim_ == 0) return {};
  auto n = static_cast<std::int64_t>(env.size());
  if (recipe_.zero_vision)
    return torch::zeros({n, feature_dim_}, torch::TensorOptions().device(device_));
  auto cpu = torch::empty({n, feature_dim_}, torch::kFloat);
  float* dst = cpu.data_ptr<float>();
  for (std::size_t i = 0; i < env.size(); ++i)
    std::memcpy(dst + i * static_cast<std::size_t>(feature_dim_), env.observations()[i].feature,
                sizeof(float) * static_cast<std::size_t>(feature_dim_));
  return cpu.to(device_);
}

RolloutLosses Seq2SeqAgent::train_rollout(sim::LowLevelEnv& env,
                                          const std::vector<const data::Episode*>& episodes,
                                          recipe::Feedback feedback) {
  return rollout(env, episodes, feedback, true, nullptr, true);
}

std::vector<eval::AgentResult> Seq2SeqAgent::decode_greedy(
    sim::LowLevelEnv& env, const std::vector<const data::Episode*>& episodes) {
  EvalScope eval_mode(*model_);
  std::vector<eval::AgentResult> results;
  rollout(env, episodes, recipe::Feedback::kArgmax, false, &results, false);
  return results;
}

namespace {

// The episodes' trajectories start at the environment's start states.
void start_results(std::vector<eval::AgentResult>* results,
                   const std::vector<const data::Episode*>& episodes, const sim::LowLevelEnv& env) {
  if (!results) return;
  results->assign(episodes.size(), {});
  for (std::size_t i = 0; i < episodes.size(); ++i) {
    (*results)[i].instr_id = episodes[i]->instr_id;
    (*results)[i].trajectory.push_back(trajectory_point(env.observations()[i]));
  }
}

// The actions taken at one step: the teacher's, sampled from the policy, or its argmax (CPU).
torch::Tensor take_actions(const torch::Tensor& logits, const torch::Tensor& target,
                           recipe::Feedback feedback) {
  if (feedback == recipe::Feedback::kTeacher) return target;
  if (feedback == recipe::Feedback::kSample)
    return torch::multinomial(torch::softmax(logits.detach(), 1), 1).squeeze(1).to(torch::kCPU);
  VLN_CHECK(feedback == recipe::Feedback::kArgmax, "feedback " << to_string(feedback));
  return logits.detach().argmax(1).to(torch::kCPU);
}

// What one step's actions do: the environment's action per agent (-1: none), the decoder's next
// input, and which agents made a real transition (not <end>); `ended` is updated.
struct StepDecision {
  std::vector<std::int64_t> env_actions, next_inputs;
  std::vector<std::int64_t> valid;  // 1 for a transition t -> t+1 with a real action
};
StepDecision decide(const torch::Tensor& action, std::vector<bool>& ended) {
  auto chosen = action.accessor<std::int64_t, 1>();
  StepDecision out{std::vector<std::int64_t>(ended.size(), -1),
                   std::vector<std::int64_t>(ended.size(), models::kIgnore),
                   std::vector<std::int64_t>(ended.size(), 0)};
  for (std::size_t i = 0; i < ended.size(); ++i) {
    if (ended[i]) continue;
    const std::int64_t a = chosen[static_cast<std::int64_t>(i)];
    out.next_inputs[i] = a;
    if (a == models::kEnd) {
      ended[i] = true;
    } else {
      out.env_actions[i] = a;
      out.valid[i] = 1;
    }
  }
  return out;
}

void record_moves(std::vector<eval::AgentResult>* results, const sim::LowLevelEnv& env,
                  const std::vector<bool>& ended, const std::vector<std::int64_t>& env_actions) {
  if (!results) return;
  for (std::size_t i = 0; i < ended.size(); ++i)
    if (!ended[i] && env_actions[i] >= 0)
      (*results)[i].trajectory.push_back(trajectory_point(env.observations()[i]));
}

}  // namespace

RolloutLosses Seq2SeqAgent::rollout(sim::LowLevelEnv& env,
                                    const std::vector<const data::Episode*>& episodes,
                                    recipe::Feedback feedback, bool train,
                                    std::vector<eval::AgentResult>* results,
                                    bool keep_representation) {
  using namespace models;
  const auto batch = static_cast<std::int64_t>(episodes.size());
  std::vector<std::vector<std::int64_t>> sequences;
  for (const auto* ep : episodes) sequences.push_back(encode(ep->instruction));
  auto [tokens, lengths] = pad_tokens(sequences);
  auto encoded = model_->encoder->forward(tokens.to(device_), lengths);
  auto h = encoded.h0, c = encoded.c0;

  env.reset(episodes);
  start_results(results, episodes, env);
  std::vector<bool> ended(episodes.size(), false);
  auto long_options = torch::TensorOptions().dtype(torch::kLong);
  auto prev_action = torch::full({batch}, kStart, long_options).to(device_);
  auto feature = features(env);
  auto visual = model_->decoder->project(feature);  // f_t itself without a projection
  std::vector<torch::Tensor> representations;       // learned h_v rows, for the collapse check
  RolloutLosses losses;
  losses.il = torch::zeros({}, torch::TensorOptions().device(device_));
  std::unique_ptr<CausalLoss> causal;
  if (model_->causal) causal = std::make_unique<CausalLoss>(model_->causal);

  for (int t = 0; t < recipe_.max_episode_len; ++t) {
    const auto& obs = env.observations();
    auto out = model_->decoder->forward(prev_action, visual, h, c, encoded);
    h = out.h;
    c = out.c;
    std::vector<std::int64_t> nav_counts(episodes.size()), targets(episodes.size());
    for (std::size_t i = 0; i < episodes.size(); ++i) {
      nav_counts[i] = obs[i].navigable_count;
      targets[i] = ended[i] ? std::int64_t{kIgnore} : obs[i].teacher_action;
    }
    auto target = torch::tensor(targets, long_options);
    auto logits = mask_forward(out.logits, torch::tensor(nav_counts, long_options));
    if (train)
      losses.il =
          losses.il + torch::nn::functional::cross_entropy(
                          logits, target.to(device_),
                          torch::nn::functional::CrossEntropyFuncOptions().ignore_index(kIgnore));
    const StepDecision step = decide(take_actions(logits, target, feedback), ended);
    auto valid = torch::tensor(step.valid, long_options).to(torch::kBool);
    env.step(step.env_actions);
    auto next_feature = features(env);
    auto next_visual = model_->decoder->project(next_feature);
    auto next_input_device = torch::tensor(step.next_inputs, long_options).to(device_);
    if (causal && train) {
      const Transition transition{
          feature,          visual,      out.h_tilde,
          next_feature,     next_visual, model_->decoder->embed_action(next_input_device),
          valid.to(device_)};
      auto h_v = add_transition(*causal, transition);
      if (keep_representation && h_v.defined())
        representations.push_back(h_v.detach().index({transition.valid}));
    }
    record_moves(results, env, ended, step.env_actions);
    prev_action = next_input_device;
    feature = next_feature;
    visual = next_visual;
    losses.steps = t + 1;
    if (std::all_of(ended.begin(), ended.end(), [](bool e) { return e; })) break;
  }
  if (causal) {
    losses.causal = causal->loss();
    add_causal_stats(*causal, losses.causal_stats);
    losses.total = losses.il + causal->weighted();
    if (!representations.empty()) losses.representation = torch::cat(representations, 0);
  } else {
    losses.causal = torch::zeros({}, torch::TensorOptions().device(device_));
    losses.total = losses.il;
  }
  return losses;
}

torch::Tensor Seq2SeqAgent::add_transition(models::CausalLoss& causal, const Transition& t) const {
  using models::CausalAttachment;
  switch (model_->config().causal_attach) {
    case CausalAttachment::kInputFeature:  // f_t -> f_{t+1}: a fixed input
      causal.add(t.feature, t.action, t.next_feature, t.feature, t.valid);
      return {};
    case CausalAttachment::kVisualProjection:  // g_t -> g_{t+1}
      causal.add(t.visual, t.action, t.next_visual, t.visual, t.valid);
      return t.visual;
    case CausalAttachment::kAttendedContext:  // h~_t -> f_{t+1}
      causal.add(t.context, t.action, t.next_feature, t.feature, t.valid);
      return t.context;
  }
  return {};
}

}  // namespace vln::agents
