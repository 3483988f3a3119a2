#include "vln/agents/seq2seq/seq2seq_agent.hpp"

#include <algorithm>
#include <cstring>

#include "vln/agents/causal_stats.hpp"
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
  out.stats["causal_transitions"] = losses.causal_transitions;
  out.stats["causal_r2"] = losses.causal_r2;
  out.stats["causal_r2_vs_copy"] = losses.causal_r2_vs_copy;
  out.stats["causal_mse_per_dim"] = losses.causal_mse_per_dim;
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
  torch::NoGradGuard no_grad;
  bool was_training = model_->is_training();
  model_->eval();
  std::vector<eval::AgentResult> results;
  rollout(env, episodes, recipe::Feedback::kArgmax, false, &results, false);
  model_->train(was_training);
  return results;
}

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
  if (results) {
    results->assign(episodes.size(), {});
    for (std::size_t i = 0; i < episodes.size(); ++i) {
      (*results)[i].instr_id = episodes[i]->instr_id;
      (*results)[i].trajectory.push_back(trajectory_point(env.observations()[i]));
    }
  }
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
    auto nav = torch::tensor(nav_counts, long_options);
    auto target = torch::tensor(targets, long_options);
    auto logits = mask_forward(out.logits, nav);
    if (train) {
      losses.il =
          losses.il + torch::nn::functional::cross_entropy(
                          logits, target.to(device_),
                          torch::nn::functional::CrossEntropyFuncOptions().ignore_index(kIgnore));
    }
    torch::Tensor action;
    if (feedback == recipe::Feedback::kTeacher) {
      action = target;
    } else if (feedback == recipe::Feedback::kSample) {
      action = torch::multinomial(torch::softmax(logits.detach(), 1), 1).squeeze(1).to(torch::kCPU);
    } else {
      VLN_CHECK(feedback == recipe::Feedback::kArgmax, "feedback " << to_string(feedback));
      action = logits.detach().argmax(1).to(torch::kCPU);
    }
    auto chosen = action.accessor<std::int64_t, 1>();
    std::vector<std::int64_t> env_actions(episodes.size(), -1);
    std::vector<std::int64_t> next_inputs(episodes.size(), kIgnore);
    std::vector<std::uint8_t> valid_rows(episodes.size(), 0);
    for (std::size_t i = 0; i < episodes.size(); ++i) {
      if (ended[i]) continue;
      std::int64_t a = chosen[static_cast<std::int64_t>(i)];
      next_inputs[i] = a;
      if (a == kEnd) {
        ended[i] = true;
      } else {
        env_actions[i] = a;
        valid_rows[i] = 1;  // transition t -> t+1 with a real action
      }
    }
    auto next_input = torch::tensor(next_inputs, long_options);
    auto valid =
        torch::tensor(std::vector<std::int64_t>(valid_rows.begin(), valid_rows.end()), long_options)
            .to(torch::kBool);
    env.step(env_actions);
    auto next_feature = features(env);
    auto next_visual = model_->decoder->project(next_feature);
    auto next_input_device = next_input.to(device_);
    if (causal && train) {
      const Transition transition{
          feature,          visual,      out.h_tilde,
          next_feature,     next_visual, model_->decoder->embed_action(next_input_device),
          valid.to(device_)};
      auto h_v = add_transition(*causal, transition);
      if (keep_representation && h_v.defined())
        representations.push_back(h_v.detach().index({transition.valid}));
    }
    if (results) {
      for (std::size_t i = 0; i < episodes.size(); ++i)
        if (!ended[i] && env_actions[i] >= 0)
          (*results)[i].trajectory.push_back(trajectory_point(env.observations()[i]));
    }
    prev_action = next_input_device;
    feature = next_feature;
    visual = next_visual;
    losses.steps = t + 1;
    if (std::all_of(ended.begin(), ended.end(), [](bool e) { return e; })) break;
  }
  if (causal) {
    losses.causal = causal->loss();
    losses.causal_transitions = causal->valid_transitions();
    losses.causal_r2 = causal->r2();
    losses.causal_r2_vs_copy = causal->r2_vs_copy();
    losses.causal_mse_per_dim = causal->mse_per_dim();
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
