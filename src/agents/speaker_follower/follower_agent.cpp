#include "vln/agents/speaker_follower/follower_agent.hpp"

#include <algorithm>

#include "vln/agents/causal_stats.hpp"
#include "vln/agents/eval_scope.hpp"
#include "vln/agents/registry.hpp"
#include "vln/agents/speaker_follower/shared.hpp"
#include "vln/core/error.hpp"
#include "vln/data/tokenizer.hpp"
#include "vln/geom/angles.hpp"

namespace vln::agents {

namespace {

constexpr std::int64_t kIgnoreTarget = -1;  // SF's CE ignore_index, for agents that ended

}  // namespace

FollowerAgent::FollowerAgent(const Workspace& workspace, torch::Device device)
    : workspace_(workspace),
      recipe_(workspace.recipe),
      device_(device),
      env_(workspace.nav_cache, workspace.features.get(),
           static_cast<std::size_t>(workspace.recipe.batch_size)) {
  check_recipe(workspace.recipe, kind());  // the registration table's combinations
  const auto config = sf_network_config(workspace, env_.embedding_dim(), kAttentionDim);
  torch::manual_seed(recipe_.seed);
  model_ = models::FollowerModel(config);
  if (auto vectors = recipe_word_vectors(workspace))
    model_->encoder->use_word_vectors(vectors->first, vectors->second, recipe_.freeze_word_vectors);
  causal_ = sf_attended_view_module(recipe_, config, device_);
  model_->to(device_);
  optimizer_ = make_optimizer(recipe_, all_parameters());
}

std::vector<torch::Tensor> FollowerAgent::all_parameters() {
  return parameters_with(*model_, causal_);
}

StepLosses FollowerAgent::train_step(const std::vector<const data::Episode*>& episodes,
                                     bool diagnose) {
  model_->train();
  if (causal_) causal_->train();
  auto rollout_losses = rollout(env_, episodes, recipe_.feedback, /*train=*/true);
  StepLosses out;
  out.total = rollout_losses.loss;
  out.terms.emplace_back("il", rollout_losses.loss);
  out.stats["steps"] = rollout_losses.steps;
  out.stats["decisions"] = rollout_losses.decisions;
  if (!rollout_losses.causal) return out;
  const auto& causal = *rollout_losses.causal;
  out.total = out.total + causal.weighted();
  out.terms.emplace_back("causal", causal.loss());
  add_causal_stats(causal, out.stats);
  if (diagnose)
    add_causal_diagnostics(causal.weighted(), rollout_losses.loss, all_parameters(),
                           rollout_losses.representation, recipe::to_string(recipe_.causal_attach),
                           out.stats);
  return out;
}

std::vector<eval::AgentResult> FollowerAgent::decode(
    const std::vector<const data::Episode*>& episodes, const DecodeOptions& options) {
  if (options.mode == "greedy") return decode_greedy(env_, episodes);
  const auto routes = candidates(episodes, options);  // refuses an unknown mode
  std::vector<eval::AgentResult> results(episodes.size());
  for (std::size_t i = 0; i < episodes.size(); ++i) {
    results[i].instr_id = episodes[i]->instr_id;
    VLN_CHECK(!routes[i].empty(), "no completed route for " << episodes[i]->instr_id);
    results[i].trajectory = routes[i].front().trajectory;
  }
  return results;
}

std::vector<NamedModule> FollowerAgent::modules() {
  std::vector<NamedModule> out = {{"model", model_.get()}};
  if (causal_) out.push_back({"causal", causal_.get()});
  return out;
}

std::vector<NamedOptimizer> FollowerAgent::optimizers() {
  return {{"optimizer", optimizer_.get()}};
}

nlohmann::json FollowerAgent::signature() const {
  return sf_signature(workspace_, kind(), model_->config());
}

std::vector<std::int64_t> FollowerAgent::encode(const std::string& instruction) const {
  return data::encode_seq2seq(*workspace_.tokenizer, recipe_.empty_instruction ? "" : instruction,
                              recipe_.max_instruction_length);
}

std::vector<eval::AgentResult> FollowerAgent::decode_greedy(
    sim::SpeakerFollowerEnv& env, const std::vector<const data::Episode*>& episodes) {
  EvalScope eval_mode(*model_);
  std::vector<eval::AgentResult> results;
  rollout(env, episodes, recipe::Feedback::kArgmax, /*train=*/false, &results);
  return results;
}

FollowerAgent::StepInputs FollowerAgent::step_inputs(const sim::SpeakerFollowerEnv& env) const {
  std::vector<std::size_t> all(env.size());
  for (std::size_t i = 0; i < all.size(); ++i) all[i] = i;
  return step_inputs(env, all);
}

FollowerAgent::StepInputs FollowerAgent::step_inputs(const sim::SpeakerFollowerEnv& env,
                                                     const std::vector<std::size_t>& slots) const {
  const auto batch = static_cast<std::int64_t>(slots.size());
  const std::int64_t dim = env.embedding_dim(), views = geom::kViewCount;
  std::int64_t most = 1;
  for (std::size_t slot : slots)
    most = std::max<std::int64_t>(most, env.observation(slot).action_count());
  auto panorama = torch::empty({batch, views, dim}, torch::kFloat);
  auto actions = torch::zeros({batch, most, dim}, torch::kFloat);
  auto padding = torch::ones({batch, most}, torch::kBool);
  auto pad = padding.accessor<bool, 2>();
  for (std::int64_t i = 0; i < batch; ++i) {
    const std::size_t agent = slots[static_cast<std::size_t>(i)];
    env.panorama_features(agent, panorama.data_ptr<float>() + i * views * dim);
    env.action_embeddings(agent, actions.data_ptr<float>() + i * most * dim);
    for (int k = 0; k < env.observation(agent).action_count(); ++k) pad[i][k] = false;
  }
  if (recipe_.zero_vision && env.feature_dim() > 0) {  // keep the loc embedding, drop the view
    panorama.narrow(2, 0, env.feature_dim()).zero_();
    actions.narrow(2, 0, env.feature_dim()).zero_();
  }
  return {panorama.to(device_), actions.to(device_), padding.to(device_)};
}

std::vector<int> FollowerAgent::choose(const torch::Tensor& logits, const std::vector<int>& teacher,
                                       recipe::Feedback feedback) const {
  if (feedback == recipe::Feedback::kTeacher) return teacher;
  torch::Tensor picked;
  if (feedback == recipe::Feedback::kSample) {
    picked = torch::multinomial(torch::softmax(logits.detach(), 1), 1).squeeze(1);
  } else {
    VLN_CHECK(feedback == recipe::Feedback::kArgmax, "feedback " << to_string(feedback));
    picked = logits.detach().argmax(1);
  }
  picked = picked.to(torch::kCPU, torch::kLong);
  auto row = picked.accessor<std::int64_t, 1>();
  std::vector<int> out(teacher.size(), -1);
  for (std::size_t i = 0; i < out.size(); ++i)
    if (teacher[i] != -1) out[i] = static_cast<int>(row[static_cast<std::int64_t>(i)]);
  return out;
}

FollowerRollout FollowerAgent::rollout(sim::SpeakerFollowerEnv& env,
                                       const std::vector<const data::Episode*>& episodes,
                                       recipe::Feedback feedback, bool train,
                                       std::vector<eval::AgentResult>* results) {
  const auto batch = static_cast<std::int64_t>(episodes.size());
  std::vector<std::vector<std::int64_t>> sequences;
  sequences.reserve(episodes.size());
  for (const auto* ep : episodes) sequences.push_back(encode(ep->instruction));
  auto [tokens, lengths] = models::pad_tokens(sequences);
  auto encoded = model_->encoder->forward(tokens.to(device_), lengths);
  auto h = encoded.h0, c = encoded.c0;
  env.reset(episodes);

  FollowerRollout out;
  out.loss = torch::zeros({}, torch::TensorOptions().device(device_));
  if (causal_ && train) out.causal = std::make_unique<models::CausalLoss>(causal_);
  torch::Tensor moved_from, moved;  // f~_t of the last step, and which agents moved then
  std::vector<torch::Tensor> representations;
  auto prev_action = torch::zeros({batch, env.embedding_dim()},
                                  torch::TensorOptions().device(device_));  // u_0
  for (int t = 0; t < recipe_.max_episode_len; ++t) {
    const std::vector<int> teacher = env.teacher_actions();
    if (std::all_of(teacher.begin(), teacher.end(), [](int a) { return a == -1; })) break;
    const StepInputs in = step_inputs(env);
    auto step =
        model_->decoder->forward(prev_action, in.panorama, in.actions, in.padding, h, c, encoded);
    h = step.h;
    c = step.c;
    if (out.causal && moved_from.defined()) {  // f~_t, u_t (= prev_action) -> f~_{t+1}
      out.causal->add(moved_from, prev_action, step.attended, moved_from, moved);
      representations.push_back(moved_from.detach().index({moved}));
    }
    if (train) {
      std::vector<std::int64_t> targets(teacher.begin(), teacher.end());  // -1 = ignored
      auto target = torch::tensor(targets, torch::kLong).to(device_);
      out.loss = out.loss +
                 torch::nn::functional::cross_entropy(
                     step.logits, target,
                     torch::nn::functional::CrossEntropyFuncOptions().ignore_index(kIgnoreTarget));
    }
    const std::vector<int> chosen = choose(step.logits, teacher, feedback);
    std::vector<std::int64_t> rows(chosen.size());
    for (std::size_t i = 0; i < chosen.size(); ++i) {
      rows[i] = std::max(chosen[i], sim::kSfStop);  // ended agents: the zero STOP row
      out.decisions += chosen[i] != -1;
    }
    auto index = torch::tensor(rows, torch::kLong).to(device_);
    prev_action = in.actions.index({torch::arange(batch, index.options()), index});
    if (out.causal) {  // a transition to learn from: a move (not STOP, not ended)
      std::vector<std::int64_t> moves(chosen.size());
      for (std::size_t i = 0; i < chosen.size(); ++i) moves[i] = chosen[i] > sim::kSfStop;
      moved = torch::tensor(moves, torch::kLong).to(device_, torch::kBool);
      moved_from = step.attended;
    }
    env.step(chosen);
    out.steps = t + 1;
  }
  if (!representations.empty()) out.representation = torch::cat(representations, 0);
  if (results) {
    results->assign(episodes.size(), {});
    for (std::size_t i = 0; i < episodes.size(); ++i) {
      (*results)[i].instr_id = episodes[i]->instr_id;
      (*results)[i].trajectory = env.trajectory(i);
    }
  }
  return out;
}

}  // namespace vln::agents
