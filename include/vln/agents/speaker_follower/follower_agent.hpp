// The Speaker-Follower follower (Fried et al. 2018; reference digest 5.1, 5.2, 5.6), agent.kind
// "follower": the networks of vln::models::FollowerModel over SF's panoramic environment
// (sim::SpeakerFollowerEnv), the rollout with teacher / sample / argmax feedback and the
// cross-entropy summed over time; greedy decoding, beam search and state-factored search (digest
// 5.5) with every completed candidate route for pragmatic rescoring (candidates()).
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "vln/agents/agent.hpp"
#include "vln/models/causal_module.hpp"
#include "vln/models/speaker_follower.hpp"
#include "vln/sim/speaker_follower_env.hpp"

namespace vln::agents {

/// One follower rollout.
struct FollowerRollout {
  torch::Tensor loss;  ///< 0-dim: sum over steps of the batch-mean CE (ended agents ignored)
  int steps = 0;       ///< panoramic decisions taken (<= max_episode_len)
  std::int64_t decisions = 0;  ///< agent-steps that counted in the loss
  /// With the module (training rollouts): f~_t, u_t -> f~_{t+1} over the moves whose next
  /// step was decoded; its rows of f~_t (detached) for the collapse check.
  std::unique_ptr<models::CausalLoss> causal;
  torch::Tensor representation;
};

/// What a search expanded, per episode (for tests and diagnostics).
struct SearchTrace {
  /// Per episode: the (viewpoint index, view index) of every expanded state, in order.
  std::vector<std::vector<std::pair<std::uint32_t, int>>> expanded;
};

class FollowerAgent : public Agent, public ReferenceWeights, public RouteProposer {
 public:
  /// The dot dimension of the visual attention and the candidate scoring (SF 256).
  static constexpr int kAttentionDim = 256;

  /// Builds the model (torch::manual_seed(recipe.seed) first) on `device`, its optimiser and
  /// an environment of recipe.batch_size agents; with causal.enabled the Causal Understanding
  /// Module (digest 7: h_v = f~_t, h_a = u_t, target f~_{t+1}, running statistics) on
  /// `causal.attach` attended_view, candidate (the same transition: u_t is the chosen
  /// candidate's row) or visual_projection (f~_t over the rows' learned projection, needs
  /// model.visual_projection > 0). Other combinations -> DataError naming the key.
  FollowerAgent(const Workspace& workspace, torch::Device device);

  std::string kind() const override { return "follower"; }
  StepLosses train_step(const std::vector<const data::Episode*>& episodes, bool diagnose) override;
  /// options.mode "greedy" (argmax rollout), "beam" or "state_factored" (the top-scoring
  /// candidate of candidates()); anything else -> DataError naming --decode.
  std::vector<eval::AgentResult> decode(const std::vector<const data::Episode*>& episodes,
                                        const DecodeOptions& options) override;
  std::vector<NamedModule> modules() override;
  std::vector<NamedOptimizer> optimizers() override;
  nlohmann::json signature() const override;
  ReferenceWeights* reference_weights() override { return this; }
  /// Speaker-Follower's encoder and decoder state dicts (follower_reference.cpp).
  ReferenceLayout reference_layout() const override;
  torch::nn::Module& reference_module() override;
  /// {"tokens", "lengths"} or {"instruction"}, "prev_action" [B,E], "panorama" [B,36,E],
  /// "actions" [B,K,E]: the first decoder step's logits [B,K].
  nlohmann::json probe(const nlohmann::json& inputs) override;

  RouteProposer* route_proposer() override { return this; }
  /// candidates(): options.mode beam or state_factored.
  std::vector<std::vector<RouteCandidate>> propose_routes(
      const std::vector<const data::Episode*>& episodes, const DecodeOptions& search) override {
    return candidates(episodes, search);
  }

  models::FollowerModel& model() { return model_; }
  torch::optim::Optimizer& optimizer() { return *optimizer_; }

  /// A rollout of at most max_episode_len panoramic steps on a caller's environment. The
  /// action taken is the teacher's, sampled from the softmax or its argmax (`feedback`
  /// "teacher" | "sample" | "argmax"); the CE against the teacher is accumulated when `train`.
  /// With `results`, one entry per episode with the environment's whole trajectory (start +
  /// the state after every low-level action).
  FollowerRollout rollout(sim::SpeakerFollowerEnv& env,
                          const std::vector<const data::Episode*>& episodes,
                          recipe::Feedback feedback, bool train,
                          std::vector<eval::AgentResult>* results = nullptr);
  /// Greedy decoding (eval mode, no grad) on a caller's environment.
  std::vector<eval::AgentResult> decode_greedy(sim::SpeakerFollowerEnv& env,
                                               const std::vector<const data::Episode*>& episodes);

  /// Completed candidate routes per episode (in episode order), sorted by score descending (ties:
  /// the order they completed in), in eval mode without gradients. options.mode:
  ///  - "beam": standard beam search of width K = options.beam_size: at each step every live
  ///    hypothesis's actions are scored, the K best extensions of the episode are kept, those that
  ///    chose STOP complete; the search ends when none is live, or when K routes completed that
  ///    score at least as well as every live one (scores only fall, so those K are final); at
  ///    max_episode_len decisions the live ones complete as they stand.
  ///  - "state_factored": best-first search keeping one hypothesis per world state (viewpoint,
  ///    heading, elevation: the scan is the episode's), the best-scoring; per iteration each
  ///    episode pops its highest-scoring hypothesis: one that chose STOP completes, one with
  ///    max_episode_len decisions completes as it stands, any other state is expanded (its STOP
  ///    and its moves join the frontier); until K routes completed or the frontier is empty.
  /// "greedy" or K < 1 -> DataError naming --decode / --beam. `trace`, if given, records the
  /// expanded states.
  std::vector<std::vector<RouteCandidate>> candidates(
      const std::vector<const data::Episode*>& episodes, const DecodeOptions& options,
      SearchTrace* trace = nullptr);

  /// The encoder input of one instruction (reversed + EOS; ablations applied).
  std::vector<std::int64_t> encode(const std::string& instruction) const;

 private:
  /// One step's decoder inputs from the environment, on the device.
  struct StepInputs {
    torch::Tensor panorama;  ///< [B, 36, E]
    torch::Tensor actions;   ///< [B, K, E], K = the batch's largest action count
    torch::Tensor padding;   ///< [B, K] bool, true past an agent's action count
  };
  StepInputs step_inputs(const sim::SpeakerFollowerEnv& env) const;
  /// The same for the given agents of `env` only (row r = agent slots[r]).
  StepInputs step_inputs(const sim::SpeakerFollowerEnv& env,
                         const std::vector<std::size_t>& slots) const;
  /// The environment searches run on, with room for `agents` agents.
  sim::SpeakerFollowerEnv& search_env(std::size_t agents);
  /// One decoder step of a search for `slots` of `env` from u_{t-1}, h, c (rows = slots) and
  /// the instructions' encoding gathered to the same rows.
  struct SearchStep {
    torch::Tensor log_probs;  ///< [rows, A] CPU double; -inf past an agent's action count
    torch::Tensor h, c;       ///< [rows, hidden] the new LSTM state
    torch::Tensor actions;    ///< [rows, A, E] the action rows (the chosen one is the next u)
  };
  SearchStep search_step(const sim::SpeakerFollowerEnv& env, const std::vector<std::size_t>& slots,
                         const torch::Tensor& u, const torch::Tensor& h, const torch::Tensor& c,
                         const models::EncoderOutput& encoded);
  std::vector<torch::Tensor> all_parameters();
  /// The chosen action per agent (-1 for ended ones), by `feedback`.
  std::vector<int> choose(const torch::Tensor& logits, const std::vector<int>& teacher,
                          recipe::Feedback feedback) const;

  const Workspace& workspace_;
  const Recipe& recipe_;
  torch::Device device_;
  models::FollowerModel model_{nullptr};
  models::CausalModule causal_{nullptr};  ///< null unless causal.enabled
  std::unique_ptr<torch::optim::Optimizer> optimizer_;
  sim::SpeakerFollowerEnv env_;
  std::unique_ptr<sim::SpeakerFollowerEnv> search_env_;
};

}  // namespace vln::agents
