// The follower's searches over panoramic actions (reference digest 5.5): standard beam search and
// state-factored best-first search. Both keep a tree of nodes per episode and return every
// completed route with its follower score s_F, for the top route (decode) or for rescoring.
#include <algorithm>
#include <functional>
#include <map>
#include <queue>

#include "vln/agents/eval_scope.hpp"
#include "vln/agents/speaker_follower/follower_agent.hpp"
#include "vln/core/error.hpp"

namespace vln::agents {

namespace {

using StateKey =
    std::pair<std::uint32_t, int>;  // viewpoint index, view index (scan: the episode's)

/// The tensors one expansion step produced; a node's decoder state is a row of one of them.
struct StoredStep {
  torch::Tensor h, c;     // [rows, hidden]
  torch::Tensor actions;  // [rows, A, E]: row `u_action` of the node's row is its u_{t-1}
};

struct Node {
  int parent = -1;  // -1: the start
  int action = -1;  // the SF action that led here (-1: the start)
  double score = 0;
  int depth = 0;  // decisions made
  bool stopped = false;
  bool expanded = false;
  bool superseded = false;  // state-factored: a better hypothesis reached the same state
  sim::SfAgentState state;  // the agent after arriving here
  std::size_t stored = 0;   // StoredStep index and row holding h, c and u of this node
  std::int64_t row = 0;
  std::int64_t u_action = 0;
};

struct EpisodeSearch {
  std::vector<Node> nodes;
  std::vector<int> live;         // beam: the hypotheses to expand, in beam order
  std::vector<int> completed;    // in completion order
  std::vector<int> expanded;     // in expansion order (the physical traversal)
  std::map<StateKey, int> best;  // state-factored: one hypothesis per state
  std::priority_queue<std::pair<double, int>> frontier;  // (score, -node id): best, then oldest
  bool done = false;
};

StateKey key_of(const sim::SfAgentState& s) {
  return {s.ix, s.view_index};
}

/// h, c and u of `nodes` as batch rows (one index_select when they share a stored step).
struct Gathered {
  torch::Tensor h, c, u;
};
Gathered gather(const std::vector<StoredStep>& stores, const std::vector<const Node*>& nodes) {
  const std::size_t first = nodes.front()->stored;
  const bool one_step = std::all_of(nodes.begin(), nodes.end(),
                                    [first](const Node* n) { return n->stored == first; });
  const auto device = stores[first].h.device();
  if (one_step) {
    std::vector<std::int64_t> rows, picks;
    for (const Node* n : nodes) rows.push_back(n->row), picks.push_back(n->u_action);
    auto row = torch::tensor(rows, torch::kLong).to(device);
    auto pick = torch::tensor(picks, torch::kLong).to(device);
    const StoredStep& s = stores[first];
    return {s.h.index_select(0, row), s.c.index_select(0, row), s.actions.index({row, pick})};
  }
  std::vector<torch::Tensor> h, c, u;
  for (const Node* n : nodes) {
    const StoredStep& s = stores[n->stored];
    h.push_back(s.h[n->row]);
    c.push_back(s.c[n->row]);
    u.push_back(s.actions[n->row][n->u_action]);
  }
  return {torch::stack(h), torch::stack(c), torch::stack(u)};
}

/// The instructions' encoding repeated to the search rows (row r = episode episode_of[r]).
models::EncoderOutput rows_of(const models::EncoderOutput& encoded,
                              const std::vector<std::int64_t>& episode_of) {
  auto index = torch::tensor(episode_of, torch::kLong).to(encoded.context.device());
  models::EncoderOutput out;
  out.context = encoded.context.index_select(0, index);
  out.pad_mask = encoded.pad_mask.index_select(0, index);
  return out;
}

Node child_of(const EpisodeSearch& search, int parent, int action, double log_prob,
              std::size_t stored, std::int64_t row) {
  const Node& p = search.nodes[static_cast<std::size_t>(parent)];
  Node n;
  n.parent = parent;
  n.action = action;
  n.score = p.score + log_prob;
  n.depth = p.depth + 1;
  n.stopped = action == sim::kSfStop;
  n.stored = stored;
  n.row = row;
  n.u_action = action;
  if (n.stopped) {
    n.state = p.state;
    n.state.ended = true;
  }
  return n;
}

data::TrajectoryPoint point_of(const graph::ScanGraph& g, const Node& n) {
  const sim::PathEntry& e = n.state.trajectory.back();
  return {g.id(e.ix), e.heading, e.elevation};
}

void append_point(std::vector<data::TrajectoryPoint>& walk, data::TrajectoryPoint p) {
  if (!walk.empty() && walk.back().viewpoint == p.viewpoint && walk.back().heading == p.heading &&
      walk.back().elevation == p.elevation)
    return;
  walk.push_back(std::move(p));
}

/// Appends the tree walk from node `from` (already the walk's last point) to node `to`.
void walk_tree(const EpisodeSearch& s, const graph::ScanGraph& g, int from, int to,
               std::vector<data::TrajectoryPoint>& walk) {
  std::vector<int> down;
  auto node = [&s](int id) -> const Node& { return s.nodes[static_cast<std::size_t>(id)]; };
  while (from != to) {
    if (node(from).depth >= node(to).depth) {
      from = node(from).parent;
      append_point(walk, point_of(g, node(from)));
    } else {
      down.push_back(to);
      to = node(to).parent;
    }
  }
  for (auto it = down.rbegin(); it != down.rend(); ++it) append_point(walk, point_of(g, node(*it)));
}

RouteCandidate candidate_of(
    const EpisodeSearch& s, const sim::SpeakerFollowerEnv& env, const graph::ScanGraph& g, int id,
    const std::shared_ptr<const std::vector<data::TrajectoryPoint>>& explored, int explored_end) {
  const Node& end = s.nodes[static_cast<std::size_t>(id)];
  RouteCandidate c;
  c.score = end.score;
  c.stopped = end.stopped;
  for (int n = id; s.nodes[static_cast<std::size_t>(n)].parent != -1;
       n = s.nodes[static_cast<std::size_t>(n)].parent) {
    const Node& node = s.nodes[static_cast<std::size_t>(n)];
    c.actions.push_back(node.action);
    if (!node.stopped) c.route.push_back(g.id(node.state.ix));
  }
  std::reverse(c.actions.begin(), c.actions.end());
  c.route.push_back(g.id(s.nodes.front().state.ix));
  std::reverse(c.route.begin(), c.route.end());
  c.start_heading = s.nodes.front().state.trajectory.front().heading;
  c.trajectory = env.trajectory(end.state);
  c.explored = explored;
  c.physical_ending = {explored->back()};  // the walk's last point, for walk_tree
  walk_tree(s, g, explored_end, id, c.physical_ending);
  c.physical_ending.erase(c.physical_ending.begin());
  return c;
}

/// Every completed route of every episode, sorted by score (stable: completion order on ties).
std::vector<std::vector<RouteCandidate>> collect(const std::vector<EpisodeSearch>& searches,
                                                 const sim::SpeakerFollowerEnv& env,
                                                 const std::vector<std::size_t>& slot_of,
                                                 SearchTrace* trace) {
  std::vector<std::vector<RouteCandidate>> out(searches.size());
  if (trace) trace->expanded.assign(searches.size(), {});
  for (std::size_t e = 0; e < searches.size(); ++e) {
    const EpisodeSearch& s = searches[e];
    const graph::ScanGraph& g = env.graph(slot_of[e]);
    std::vector<data::TrajectoryPoint> explored = {point_of(g, s.nodes.front())};
    int at = 0;
    for (int id : s.expanded) {
      walk_tree(s, g, at, id, explored);
      at = id;
      if (trace) trace->expanded[e].push_back(key_of(s.nodes[static_cast<std::size_t>(id)].state));
    }
    const auto shared =
        std::make_shared<const std::vector<data::TrajectoryPoint>>(std::move(explored));
    for (int id : s.completed) out[e].push_back(candidate_of(s, env, g, id, shared, at));
    std::stable_sort(
        out[e].begin(), out[e].end(),
        [](const RouteCandidate& a, const RouteCandidate& b) { return a.score > b.score; });
  }
  return out;
}

}  // namespace

sim::SpeakerFollowerEnv& FollowerAgent::search_env(std::size_t agents) {
  if (!search_env_ || search_env_->capacity() < agents)
    search_env_ = std::make_unique<sim::SpeakerFollowerEnv>(workspace_.nav_cache,
                                                            workspace_.features.get(), agents);
  return *search_env_;
}

FollowerAgent::SearchStep FollowerAgent::search_step(const sim::SpeakerFollowerEnv& env,
                                                     const std::vector<std::size_t>& slots,
                                                     const torch::Tensor& u, const torch::Tensor& h,
                                                     const torch::Tensor& c,
                                                     const models::EncoderOutput& encoded) {
  const StepInputs in = step_inputs(env, slots);
  auto step = model_->decoder->forward(u, in.panorama, in.actions, in.padding, h, c, encoded);
  return {torch::log_softmax(step.logits, 1).to(torch::kCPU, torch::kDouble), step.h, step.c,
          in.actions};
}

namespace {

/// What both searches share: the encoded instructions, the stored steps and the trees.
struct SearchContext {
  models::EncoderOutput encoded;
  std::vector<StoredStep> stores;
  std::vector<EpisodeSearch> searches;
};

/// Starts one tree per episode at the state in env slot slot_of[e]; the start's decoder state is
/// the encoder's (h0, c0) and u_0 = 0 (row 0 of a zero action tensor).
void plant_roots(SearchContext& ctx, const sim::SpeakerFollowerEnv& env,
                 const std::vector<std::size_t>& slot_of) {
  const auto n = static_cast<std::int64_t>(slot_of.size());
  ctx.stores.push_back({ctx.encoded.h0, ctx.encoded.c0,
                        torch::zeros({n, 1, env.embedding_dim()}, ctx.encoded.h0.options())});
  ctx.searches.assign(slot_of.size(), {});
  for (std::size_t e = 0; e < slot_of.size(); ++e) {
    Node root;
    root.state = env.state(slot_of[e]);
    root.row = static_cast<std::int64_t>(e);
    ctx.searches[e].nodes.push_back(std::move(root));
  }
}

/// Decodes one step for the given nodes (row r: node nodes[r] in env slot slots[r] of episode
/// episode_of[r]), appends its StoredStep to the context and returns the log-probs [rows, A].
using Expand = std::function<torch::Tensor(const std::vector<std::size_t>& slots,
                                           const std::vector<const Node*>& nodes,
                                           const std::vector<std::int64_t>& episode_of)>;

/// The best K extensions of one episode's live hypotheses (rows first_row.. of log_probs), by
/// score; ties keep the earlier hypothesis and the lower action (so K = 1 is the argmax rollout).
struct Extension {
  double score;
  double log_prob;
  int parent;
  int action;
  std::int64_t row;
};
std::vector<Extension> best_extensions(const EpisodeSearch& s, const sim::SpeakerFollowerEnv& env,
                                       std::size_t first_slot, const torch::Tensor& log_probs,
                                       std::int64_t first_row, std::size_t beam_size) {
  auto lp = log_probs.accessor<double, 2>();
  std::vector<Extension> all;
  for (std::size_t j = 0; j < s.live.size(); ++j) {
    const Node& n = s.nodes[static_cast<std::size_t>(s.live[j])];
    const auto row = first_row + static_cast<std::int64_t>(j);
    const int count = env.observation(first_slot + j).action_count();
    for (int a = 0; a < count; ++a)
      all.push_back({n.score + lp[row][a], lp[row][a], s.live[j], a, row});
  }
  std::stable_sort(all.begin(), all.end(),
                   [](const Extension& a, const Extension& b) { return a.score > b.score; });
  if (all.size() > beam_size) all.resize(beam_size);
  return all;
}

/// Scores only fall as a route grows, so once K routes completed that score at least as well as
/// every live hypothesis, the K best are final. (Ending at the K-th completion instead lets early,
/// poorly scored STOPs of a small action list end the search before the best route stops.)
bool no_live_can_enter(const EpisodeSearch& s, std::size_t beam_size) {
  if (s.completed.size() < beam_size) return false;
  std::vector<double> scores;
  for (int id : s.completed) scores.push_back(s.nodes[static_cast<std::size_t>(id)].score);
  std::nth_element(scores.begin(), scores.begin() + static_cast<std::ptrdiff_t>(beam_size - 1),
                   scores.end(), std::greater<double>());
  const double kth = scores[beam_size - 1];
  return std::all_of(s.live.begin(), s.live.end(),
                     [&](int id) { return s.nodes[static_cast<std::size_t>(id)].score <= kth; });
}

/// The chosen extensions become the episode's nodes: STOPs complete, moves are acted out in the
/// episode's slots (first_slot + their rank) from their parent's saved state and become live.
void advance_beam(EpisodeSearch& s, sim::SpeakerFollowerEnv& env, std::size_t first_slot,
                  const std::vector<Extension>& chosen, std::size_t stored) {
  std::vector<int> live;
  for (const Extension& x : chosen) {
    s.nodes.push_back(child_of(s, x.parent, x.action, x.log_prob, stored, x.row));
    const int id = static_cast<int>(s.nodes.size()) - 1;
    if (x.action == sim::kSfStop) {
      s.completed.push_back(id);
      continue;
    }
    const std::size_t slot = first_slot + live.size();
    env.set_state(slot, s.nodes[static_cast<std::size_t>(x.parent)].state);
    env.step(slot, x.action);
    s.nodes.back().state = env.state(slot);
    live.push_back(id);
  }
  s.live = std::move(live);
}

std::vector<std::vector<RouteCandidate>> beam_search(SearchContext& ctx,
                                                     sim::SpeakerFollowerEnv& env,
                                                     std::size_t beam_size, int max_len,
                                                     const Expand& expand, SearchTrace* trace) {
  const std::size_t episodes = ctx.searches.size();
  std::vector<std::size_t> slot_of(episodes);
  for (std::size_t e = 0; e < episodes; ++e) {
    slot_of[e] = e * beam_size;
    ctx.searches[e].live = {0};
  }
  for (int t = 0; t < max_len; ++t) {
    std::vector<std::size_t> slots;
    std::vector<const Node*> nodes;
    std::vector<std::int64_t> episode_of, first_row(episodes, 0);
    for (std::size_t e = 0; e < episodes; ++e) {
      EpisodeSearch& s = ctx.searches[e];
      first_row[e] = static_cast<std::int64_t>(slots.size());
      if (s.done) continue;
      for (std::size_t j = 0; j < s.live.size(); ++j) {
        slots.push_back(slot_of[e] + j);
        nodes.push_back(&s.nodes[static_cast<std::size_t>(s.live[j])]);
        episode_of.push_back(static_cast<std::int64_t>(e));
        s.expanded.push_back(s.live[j]);
      }
    }
    if (slots.empty()) break;
    const torch::Tensor log_probs = expand(slots, nodes, episode_of);
    const std::size_t stored = ctx.stores.size() - 1;
    for (std::size_t e = 0; e < episodes; ++e) {
      EpisodeSearch& s = ctx.searches[e];
      if (s.done) continue;
      advance_beam(s, env, slot_of[e],
                   best_extensions(s, env, slot_of[e], log_probs, first_row[e], beam_size), stored);
      // As the reference does, hypotheses still live at the step limit complete as they stand
      // (without a STOP decision and its log-prob).
      if (t + 1 == max_len) s.completed.insert(s.completed.end(), s.live.begin(), s.live.end());
      s.done = s.live.empty() || t + 1 == max_len || no_live_can_enter(s, beam_size);
    }
  }
  return collect(ctx.searches, env, slot_of, trace);
}

/// The highest-scoring unexpanded hypothesis of an episode, or -1 when none is left.
int pop_best(EpisodeSearch& s) {
  while (!s.frontier.empty()) {
    const int id = -s.frontier.top().second;
    s.frontier.pop();
    const Node& n = s.nodes[static_cast<std::size_t>(id)];
    if (!n.superseded && !n.expanded) return id;
  }
  return -1;
}

/// Adds node `child` unless its state already holds a hypothesis that was expanded or scores at
/// least as well; a worse unexpanded one is superseded.
void offer(EpisodeSearch& s, Node child) {
  const StateKey key = key_of(child.state);
  const auto it = s.best.find(key);
  if (it != s.best.end()) {
    Node& held = s.nodes[static_cast<std::size_t>(it->second)];
    if (held.expanded || held.score >= child.score) return;
    held.superseded = true;
  }
  s.nodes.push_back(std::move(child));
  const int id = static_cast<int>(s.nodes.size()) - 1;
  s.best[key] = id;
  s.frontier.push({s.nodes.back().score, -id});
}

/// The successors of expanded node `id` (env slot `slot` holds its state; its log-probs are row
/// `row`): its STOP joins the frontier, each move is acted out from its state and offered.
void offer_successors(EpisodeSearch& s, sim::SpeakerFollowerEnv& env, std::size_t slot, int id,
                      const torch::Tensor& log_probs, std::int64_t row, std::size_t stored) {
  auto lp = log_probs.accessor<double, 2>();
  const int count = env.observation(slot).action_count();
  s.nodes.push_back(child_of(s, id, sim::kSfStop, lp[row][sim::kSfStop], stored, row));
  s.frontier.push({s.nodes.back().score, -(static_cast<int>(s.nodes.size()) - 1)});
  const sim::SfAgentState from = s.nodes[static_cast<std::size_t>(id)].state;
  for (int a = 1; a < count; ++a) {
    if (a > 1) env.set_state(slot, from);
    env.step(slot, a);
    Node child = child_of(s, id, a, lp[row][a], stored, row);
    child.state = env.state(slot);
    offer(s, std::move(child));
  }
}

std::vector<std::vector<RouteCandidate>> state_factored_search(SearchContext& ctx,
                                                               sim::SpeakerFollowerEnv& env,
                                                               std::size_t beam_size, int max_len,
                                                               const Expand& expand,
                                                               SearchTrace* trace) {
  const std::size_t episodes = ctx.searches.size();
  std::vector<std::size_t> slot_of(episodes);
  for (std::size_t e = 0; e < episodes; ++e) {
    slot_of[e] = e;
    EpisodeSearch& s = ctx.searches[e];
    s.best[key_of(s.nodes.front().state)] = 0;
    s.frontier.push({0.0, 0});
  }
  while (true) {
    std::vector<std::size_t> slots;
    std::vector<const Node*> nodes;
    std::vector<std::int64_t> episode_of;
    std::vector<int> ids;
    bool searching = false;
    for (std::size_t e = 0; e < episodes; ++e) {
      EpisodeSearch& s = ctx.searches[e];
      if (s.done) continue;
      const int id = pop_best(s);
      if (id == -1) {
        s.done = true;
        continue;
      }
      searching = true;
      Node& n = s.nodes[static_cast<std::size_t>(id)];
      n.expanded = true;
      // A route completes when it is the best thing left: one that chose STOP, or one at the
      // step limit, completed as it stands (no STOP decision and its log-prob).
      if (n.stopped || n.depth >= max_len) {
        s.completed.push_back(id);
        s.done = s.completed.size() >= beam_size;
        if (!n.stopped) s.expanded.push_back(id);
        continue;
      }
      s.expanded.push_back(id);
      env.set_state(slot_of[e], n.state);
      slots.push_back(slot_of[e]);
      nodes.push_back(&n);
      episode_of.push_back(static_cast<std::int64_t>(e));
      ids.push_back(id);
    }
    if (!searching) break;
    if (slots.empty()) continue;
    const torch::Tensor log_probs = expand(slots, nodes, episode_of);
    const std::size_t stored = ctx.stores.size() - 1;
    for (std::size_t r = 0; r < slots.size(); ++r)
      offer_successors(ctx.searches[static_cast<std::size_t>(episode_of[r])], env, slots[r], ids[r],
                       log_probs, static_cast<std::int64_t>(r), stored);
  }
  return collect(ctx.searches, env, slot_of, trace);
}

}  // namespace

std::vector<std::vector<RouteCandidate>> FollowerAgent::candidates(
    const std::vector<const data::Episode*>& episodes, const DecodeOptions& options,
    SearchTrace* trace) {
  const bool beam = options.mode == "beam";
  if (!beam && options.mode != "state_factored")
    throw DataError("--decode", options.mode, "decode",
                    "expected beam or state_factored for candidate routes (greedy has one)");
  if (options.beam_size < 1)
    throw DataError("--beam", std::to_string(options.beam_size), "beam",
                    "expected a beam size of at least 1");
  EvalScope eval_mode(*model_);
  const auto beam_size = static_cast<std::size_t>(options.beam_size);
  SearchContext ctx;
  std::vector<std::vector<std::int64_t>> sequences;
  for (const auto* ep : episodes) sequences.push_back(encode(ep->instruction));
  auto [tokens, lengths] = models::pad_tokens(sequences);
  ctx.encoded = model_->encoder->forward(tokens.to(device_), lengths);

  // Beam: episode e's hypotheses live in slots e*K .. e*K+K-1; state-factored: slot e.
  const std::size_t per_episode = beam ? beam_size : 1;
  sim::SpeakerFollowerEnv& env = search_env(episodes.size() * per_episode);
  std::vector<const data::Episode*> repeated;
  for (const auto* ep : episodes) repeated.insert(repeated.end(), per_episode, ep);
  env.reset(repeated);
  std::vector<std::size_t> slot_of(episodes.size());
  for (std::size_t e = 0; e < episodes.size(); ++e) slot_of[e] = e * per_episode;
  plant_roots(ctx, env, slot_of);

  const Expand expand = [&](const std::vector<std::size_t>& slots,
                            const std::vector<const Node*>& nodes,
                            const std::vector<std::int64_t>& episode_of) {
    const Gathered in = gather(ctx.stores, nodes);
    SearchStep step = search_step(env, slots, in.u, in.h, in.c, rows_of(ctx.encoded, episode_of));
    ctx.stores.push_back({step.h, step.c, step.actions});
    return step.log_probs;
  };
  const int max_len = recipe_.max_episode_len;
  return beam ? beam_search(ctx, env, beam_size, max_len, expand, trace)
              : state_factored_search(ctx, env, beam_size, max_len, expand, trace);
}

}  // namespace vln::agents
