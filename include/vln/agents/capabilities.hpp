// The optional capabilities of an agent beyond training and decoding (agent.hpp): what
// pragmatic inference and back-translation ask an agent for, instead of asking for its type.
// An agent offers one by deriving from it and returning itself from the matching accessor of
// Agent (route_proposer(), route_scorer(), back_translation_speaker(),
// back_translation_listener()); the rest return null.
#pragma once

#include <torch/torch.h>

#include <memory>
#include <string>
#include <vector>

#include "vln/data/episode.hpp"
#include "vln/data/trajectory.hpp"
#include "vln/recipe/recipe.hpp"

namespace vln::agents {

struct DecodeOptions;

/// One completed route of a search (beam or state-factored), what pragmatic rescoring needs.
struct RouteCandidate {
  /// s_F = sum over the route's decisions of log P_F(chosen action) (log-softmax over the action
  /// list; STOP included when the route stopped), in the model's eval mode.
  double score = 0;
  /// The decisions, as indices into each step's action list (the follower: kSfStop = 0,
  /// candidate k is k + 1; ends with it iff `stopped`); empty where the search does not say.
  std::vector<int> actions;
  /// True when the route chose STOP; false when it was completed as it stood at the step limit.
  bool stopped = false;
  /// The panoramic route: viewpoint ids, the start first, then one per move.
  std::vector<std::string> route;
  double start_heading = 0;  ///< radians, the episode's start heading
  /// The route acted out: start + the state after every low-level action (a results entry).
  std::vector<data::TrajectoryPoint> trajectory;
  /// The search's walk over every state it expanded, in order, along the search tree (up to the
  /// common ancestor, down to the next state: consecutive points are the same or neighbouring
  /// viewpoints); one point per panoramic state (viewpoint, heading, elevation). Shared by the
  /// episode's candidates: one copy per episode, not one per candidate (thousands of points).
  /// Null for a search that walks no tree.
  std::shared_ptr<const std::vector<data::TrajectoryPoint>> explored;
  /// The walk on from the end of `explored` down to this route's last state.
  std::vector<data::TrajectoryPoint> physical_ending;
  /// explored + physical_ending: every state the search visited, ending with this route's last
  /// state. For --physical-traversal (digest 5.5).
  std::vector<data::TrajectoryPoint> physical_trajectory() const;
};

/// A listener whose search proposes candidate routes (pragmatic inference reranks them).
class RouteProposer {
 public:
  virtual ~RouteProposer() = default;
  /// Completed candidate routes per episode (in episode order), best first, in eval mode
  /// without gradients. A search it does not have -> DataError naming --search.
  virtual std::vector<std::vector<RouteCandidate>> propose_routes(
      const std::vector<const data::Episode*>& episodes, const DecodeOptions& search) = 0;
};

/// A speaker that scores an instruction given a route: the speaker score s_S.
class RouteScorer {
 public:
  virtual ~RouteScorer() = default;
  /// Per episode: the sum over its instruction's target tokens of log P(token | route =
  /// episode.path from episode.heading, previous tokens), eval mode, no gradient.
  virtual std::vector<double> score_routes(const std::vector<const data::Episode*>& episodes) = 0;
};

/// A speaker for back-translation with environmental dropout (digest 6.5).
class BackTranslationSpeaker {
 public:
  virtual ~BackTranslationSpeaker() = default;
  /// One instruction text per route, written greedily under `visual_mask` ([B, T >= each
  /// route's length, feature_dim], or undefined: no mask).
  virtual std::vector<std::string> back_translate(const std::vector<const data::Episode*>& routes,
                                                  const torch::Tensor& visual_mask) = 0;
};

/// Back-translation's settings (recipe back_translation.*) with the speaker that writes.
struct BackTranslation {
  BackTranslationSpeaker* speaker = nullptr;  ///< its best checkpoint loaded; outlives the agent
  std::vector<data::Episode> paths;           ///< the augmentation paths (instructions ignored)
  recipe::MaskScope scope = recipe::MaskScope::kBatch;
  double real_ml_weight = 0.2, augmented_ml_weight = 0.6;  ///< EnvDrop's hard-coded weights
};

/// A listener that trains with back-translation.
class BackTranslationListener {
 public:
  virtual ~BackTranslationListener() = default;
  /// Every training step adds the same rollouts on as many augmentation paths, with the
  /// speaker's instructions under each rollout's environmental-dropout mask.
  virtual void set_back_translation(BackTranslation back_translation) = 0;
};

}  // namespace vln::agents
