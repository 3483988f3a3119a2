#include "vln/agents/envdrop/envdrop_beam.hpp"

#include <algorithm>
#include <limits>

#include "vln/geom/angles.hpp"

namespace vln::agents {

namespace {

struct Hypothesis {
  sim::PanoramicState state;
  torch::Tensor h_tilde, c;  ///< [hidden] the recurrent state after its last decision
  double score = 0;
  std::vector<std::uint32_t> visited;  ///< viewpoint indices, start included
};

struct Expansion {
  double score = 0;
  std::size_t from = 0;
  int choice = 0;  ///< candidate index; == candidate count: STOP
};

// Every expansion of every live hypothesis (masked candidates left out), best first; ties keep
// the (hypothesis, candidate) order, so a beam of one takes the argmax as greedy decoding does.
std::vector<Expansion> expansions(const std::vector<Hypothesis>& live, const sim::PanoramicEnv& env,
                                  const torch::Tensor& log_probs, bool mask_visited) {
  auto lp = log_probs.accessor<double, 2>();
  std::vector<Expansion> out;
  for (std::size_t i = 0; i < live.size(); ++i) {
    const auto& candidates = env.observation(i).candidates;
    for (std::size_t k = 0; k <= candidates.size(); ++k) {
      const bool stop = k == candidates.size();
      const auto& seen = live[i].visited;
      if (mask_visited && !stop &&
          std::find(seen.begin(), seen.end(), candidates[k].ix) != seen.end())
        continue;
      out.push_back({live[i].score + lp[static_cast<std::int64_t>(i)][static_cast<std::int64_t>(k)],
                     i, static_cast<int>(k)});
    }
  }
  std::stable_sort(out.begin(), out.end(),
                   [](const Expansion& a, const Expansion& b) { return a.score > b.score; });
  return out;
}

class EpisodeSearch {
 public:
  EpisodeSearch(EnvDropAgent& agent, const Workspace& workspace, const EnvDropBeamOptions& options)
      : agent_(agent),
        options_(options),
        env_(std::make_shared<const sim::PanoramaCache>(workspace.nav_cache),
             workspace.features.get(), static_cast<std::size_t>(options.beam_size)),
        mover_(std::make_shared<const sim::PanoramaCache>(workspace.nav_cache),
               workspace.features.get(), 1) {}

  std::vector<EnvDropRoute> run(const data::Episode& episode) {
    auto [tokens, lengths] = models::pad_tokens({agent_.encode(episode.instruction)});
    const auto device = agent_.model()->encoder->parameters().front().device();
    auto encoded = agent_.model()->encoder->forward(tokens.to(device), lengths);
    mover_.reset({&episode});
    std::vector<Hypothesis> live(1);
    live[0].state = mover_.state(0);
    live[0].h_tilde = encoded.h0[0];  // EnvDrop: the encoder's h0 serves as h~_0
    live[0].c = encoded.c0[0];
    live[0].visited = {live[0].state.ix};
    std::vector<Hypothesis> finished;
    for (int t = 0; t < options_.max_steps && !live.empty(); ++t)
      live = step(episode, live, encoded, finished);
    for (auto& h : live) finished.push_back(std::move(h));  // out of steps: as they stand
    std::stable_sort(finished.begin(), finished.end(),
                     [](const Hypothesis& a, const Hypothesis& b) { return a.score > b.score; });
    std::vector<EnvDropRoute> out;
    for (const auto& h : finished) {
      if (static_cast<int>(out.size()) == options_.beam_size) break;
      mover_.set_state(0, h.state);
      out.push_back({{episode.instr_id, mover_.trajectory(0)}, h.score});
    }
    return out;
  }

 private:
  std::vector<Hypothesis> step(const data::Episode& episode, const std::vector<Hypothesis>& live,
                               const models::EncoderOutput& encoded,
                               std::vector<Hypothesis>& finished) {
    const auto n = static_cast<std::int64_t>(live.size());
    env_.reset(std::vector<const data::Episode*>(live.size(), &episode));
    std::vector<torch::Tensor> h, c;
    for (std::size_t i = 0; i < live.size(); ++i) {
      env_.set_state(i, live[i].state);
      h.push_back(live[i].h_tilde);
      c.push_back(live[i].c);
    }
    const auto in = agent_.step_inputs(env_);
    models::EncoderOutput context;
    context.context = encoded.context.expand({n, encoded.context.size(1), encoded.context.size(2)});
    context.pad_mask = encoded.pad_mask.expand({n, encoded.pad_mask.size(1)});
    auto out = agent_.model()->decoder->forward(in.angle, in.views, in.candidates, in.padding,
                                                torch::stack(h), torch::stack(c), context);
    const auto log_probs = torch::log_softmax(out.logits, 1).to(torch::kCPU, torch::kDouble);
    std::vector<Hypothesis> next;
    int kept = 0;
    for (const auto& e : expansions(live, env_, log_probs, options_.mask_visited)) {
      if (kept++ == options_.beam_size) break;
      Hypothesis grown = live[e.from];
      grown.score = e.score;
      grown.h_tilde = out.h_tilde[static_cast<std::int64_t>(e.from)];
      grown.c = out.c[static_cast<std::int64_t>(e.from)];
      const auto stop = static_cast<int>(env_.observation(e.from).candidates.size());
      if (e.choice == stop) {
        finished.push_back(std::move(grown));
        continue;
      }
      mover_.set_state(0, grown.state);
      mover_.step({e.choice});
      grown.state = mover_.state(0);
      grown.visited.push_back(grown.state.ix);
      next.push_back(std::move(grown));
    }
    return next;
  }

  EnvDropAgent& agent_;
  EnvDropBeamOptions options_;
  sim::PanoramicEnv env_, mover_;
};

}  // namespace

std::vector<std::vector<EnvDropRoute>> envdrop_beam_search(
    EnvDropAgent& agent, const Workspace& workspace,
    const std::vector<const data::Episode*>& episodes, const EnvDropBeamOptions& options) {
  VLN_CHECK(options.beam_size >= 1 && options.max_steps >= 1,
            "beam " << options.beam_size << " steps " << options.max_steps);
  torch::NoGradGuard no_grad;
  EpisodeSearch search(agent, workspace, options);
  std::vector<std::vector<EnvDropRoute>> out;
  out.reserve(episodes.size());
  for (const auto* episode : episodes) out.push_back(search.run(*episode));
  return out;
}

}  // namespace vln::agents
