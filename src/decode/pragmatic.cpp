#include "vln/decode/pragmatic.hpp"

#include <algorithm>
#include <cmath>
#include <functional>
#include <iomanip>
#include <sstream>

#include "vln/agents/agent.hpp"
#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/core/progress.hpp"
#include "vln/data/dataset.hpp"
#include "vln/decode/speaker_run.hpp"
#include "vln/eval/metrics.hpp"
#include "vln/eval/results.hpp"
#include "vln/train/run_dir.hpp"

namespace vln::decode {

using train::load_run;
using train::LoadedRun;

using nlohmann::json;

namespace {

// One episode's candidates with both scores.
struct Scored {
  std::vector<double> follower, speaker;
  std::vector<agents::RouteCandidate> routes;
};

struct SplitCandidates {
  std::vector<data::Episode> episodes;
  std::vector<Scored> scored;  ///< per episode
  double sigma_follower = 1, sigma_speaker = 1;
};

// Population standard deviation over every candidate of the split (1 when it is 0, so a
// constant score does not divide by zero: it then cannot change the ranking anyway).
double spread(const std::vector<Scored>& scored, bool speaker) {
  double sum = 0, sum2 = 0;
  std::size_t n = 0;
  for (const auto& s : scored)
    for (double v : speaker ? s.speaker : s.follower) {
      sum += v;
      sum2 += v * v;
      ++n;
    }
  if (n == 0) return 1;
  const double mean = sum / static_cast<double>(n);
  const double var = std::max(0.0, sum2 / static_cast<double>(n) - mean * mean);
  return var > 0 ? std::sqrt(var) : 1;
}

// The follower's candidates of every episode, then the speaker's score of each.
// Who proposes routes (the follower's or EnvDrop's listener's search) and who scores them.
using CandidateSource = std::function<std::vector<std::vector<agents::RouteCandidate>>(
    const std::vector<const data::Episode*>&)>;
using SpeakerScores = std::function<std::vector<double>(const std::vector<const data::Episode*>&)>;

SplitCandidates score_split(const CandidateSource& candidates, const SpeakerScores& speaker_score,
                            std::vector<data::Episode> episodes, std::size_t batch_size,
                            bool progress, const std::string& split) {
  SplitCandidates out;
  out.episodes = std::move(episodes);
  ProgressBar bar("search " + split, static_cast<std::int64_t>(out.episodes.size()), "episodes",
                  progress);
  for (std::size_t begin = 0; begin < out.episodes.size(); begin += batch_size) {
    const std::size_t end = std::min(out.episodes.size(), begin + batch_size);
    std::vector<const data::Episode*> batch;
    for (std::size_t i = begin; i < end; ++i) batch.push_back(&out.episodes[i]);
    auto found = candidates(batch);
    // Each candidate as an episode (its route, the instruction) for the speaker.
    std::vector<data::Episode> as_routes;
    for (std::size_t i = 0; i < found.size(); ++i)
      for (const auto& c : found[i]) {
        data::Episode e = *batch[i];
        e.path = c.route;
        e.heading = c.start_heading;
        as_routes.push_back(std::move(e));
      }
    std::vector<const data::Episode*> pointers;
    for (const auto& e : as_routes) pointers.push_back(&e);
    const auto speaker_scores = speaker_score(pointers);
    std::size_t next = 0;
    for (auto& candidates : found) {
      Scored s;
      for (auto& c : candidates) {
        s.follower.push_back(c.score);
        s.speaker.push_back(speaker_scores[next++]);
        s.routes.push_back(std::move(c));
      }
      out.scored.push_back(std::move(s));
    }
    bar.tick(static_cast<std::int64_t>(end - begin));
  }
  bar.finish();
  out.sigma_follower = spread(out.scored, false);
  out.sigma_speaker = spread(out.scored, true);
  return out;
}

std::vector<eval::AgentResult> choose_routes(const SplitCandidates& split, double lambda,
                                             bool physical) {
  std::vector<eval::AgentResult> out(split.episodes.size());
  for (std::size_t i = 0; i < out.size(); ++i) {
    const auto& s = split.scored[i];
    VLN_CHECK(!s.routes.empty(), "no candidate route for " << split.episodes[i].instr_id);
    const auto k =
        pragmatic_choice(s.speaker, s.follower, lambda, split.sigma_speaker, split.sigma_follower);
    out[i].instr_id = split.episodes[i].instr_id;
    out[i].trajectory = physical ? s.routes[k].physical_trajectory() : s.routes[k].trajectory;
  }
  return out;
}

std::vector<double> lambda_grid(const PragmaticOptions& options) {
  if (!options.lambda_grid.empty()) return options.lambda_grid;
  std::vector<double> grid;
  for (int k = 0; k <= 20; ++k) grid.push_back(k / 20.0);  // 0.95 (the paper's) is on it
  return grid;
}

// The sweep on the selection split: the lambda with the best SR, ties to the lower NE (then the
// smaller lambda); every lambda's SR, NE and SPL for the record.
std::pair<double, json> choose_lambda(const SplitCandidates& selection,
                                      const eval::Evaluator& evaluator,
                                      const std::vector<double>& grid) {
  json sweep = json::array();
  double best_lambda = 0, best_sr = -1, best_ne = 0;
  for (double lambda : grid) {
    const auto report = evaluator.evaluate(choose_routes(selection, lambda, false),
                                           "pragmatic lambda " + std::to_string(lambda));
    const auto& s = report.summary;
    sweep.push_back(
        {{"lambda", lambda}, {"sr", s.success_rate}, {"ne", s.nav_error}, {"spl", s.spl}});
    if (s.success_rate > best_sr || (s.success_rate == best_sr && s.nav_error < best_ne)) {
      best_sr = s.success_rate;
      best_ne = s.nav_error;
      best_lambda = lambda;
    }
  }
  return {best_lambda, sweep};
}

void check_options(const PragmaticOptions& options, const std::string& split) {
  if (options.search.mode != "beam" && options.search.mode != "state_factored")
    throw DataError("--search", options.search.mode, "--search",
                    "pragmatic inference rescores the candidates of beam or state_factored");
  if (options.lambda && !(*options.lambda >= 0 && *options.lambda <= 1))
    throw DataError("--lambda", std::to_string(*options.lambda), "--lambda", "expected 0 to 1");
  if (options.speaker_run.empty())
    throw DataError("--speaker", "", "--speaker", "pragmatic inference needs a speaker run");
  if (!options.lambda && options.lambda_split == split && !options.select_on_reported_split)
    throw DataError("--lambda-split", options.lambda_split, "--lambda-split",
                    "lambda would be chosen on the split it is reported on (" + split +
                        "); name another split, fix --lambda, or pass "
                        "--select-on-reported-split and say so in the report");
}

}  // namespace

std::size_t pragmatic_choice(const std::vector<double>& speaker_scores,
                             const std::vector<double>& follower_scores, double lambda,
                             double sigma_speaker, double sigma_follower) {
  VLN_CHECK(speaker_scores.size() == follower_scores.size() && !speaker_scores.empty(),
            speaker_scores.size() << " speaker vs " << follower_scores.size() << " follower");
  std::size_t best = 0;
  double best_value = -std::numeric_limits<double>::infinity();
  for (std::size_t k = 0; k < speaker_scores.size(); ++k) {
    const double value = lambda * speaker_scores[k] / sigma_speaker +
                         (1 - lambda) * follower_scores[k] / sigma_follower;
    if (value > best_value) {
      best_value = value;
      best = k;
    }
  }
  return best;
}

PragmaticDecode decode_pragmatic(const std::string& run_dir, const std::string& checkpoint,
                                 const std::string& split,
                                 const std::vector<data::Episode>& episodes,
                                 const PragmaticOptions& options, const std::string& data_dir,
                                 const std::string& connectivity, bool progress) {
  check_options(options, split);
  std::vector<std::string> overrides;
  if (!data_dir.empty()) overrides.push_back("data.dir=" + json(data_dir).dump());
  if (!connectivity.empty()) overrides.push_back("data.connectivity=" + json(connectivity).dump());
  LoadedRun follower_run = load_run(run_dir, checkpoint, overrides);
  LoadedRun speaker_run = load_run(options.speaker_run, options.speaker_checkpoint, overrides);
  auto* proposer = follower_run.agent->route_proposer();
  auto* scorer = speaker_run.agent->route_scorer();
  if (!proposer)
    throw DataError(
        run_dir, "", "--run",
        "pragmatic inference needs a listener whose search proposes routes; agent.kind " +
            follower_run.agent->kind() + " has none");
  if (!scorer)
    throw DataError(options.speaker_run, "", "--speaker",
                    "pragmatic inference needs a speaker that scores routes; agent.kind " +
                        speaker_run.agent->kind() + " does not");
  const auto& ws = *follower_run.workspace;
  const auto batch = static_cast<std::size_t>(ws.recipe.batch_size);
  CandidateSource candidates = [&](const std::vector<const data::Episode*>& b) {
    return proposer->propose_routes(b, options.search);
  };
  SpeakerScores speaker_scores = [&](const std::vector<const data::Episode*>& routes) {
    return scorer->score_routes(routes);
  };
  auto search = [&](std::vector<data::Episode> split_episodes, const std::string& name) {
    return score_split(candidates, speaker_scores, std::move(split_episodes), batch, progress,
                       name);
  };

  PragmaticDecode out;
  out.choice = {{"follower_run", run_dir},
                {"follower_checkpoint", follower_run.checkpoint_path},
                {"speaker_run", options.speaker_run},
                {"speaker_checkpoint", speaker_run.checkpoint_path},
                {"search", options.search.mode},
                {"beam_size", options.search.beam_size},
                {"physical_traversal", options.physical_traversal},
                {"reported_split", split}};
  if (options.lambda) {
    out.lambda = *options.lambda;
    out.choice["lambda_source"] = "given";
  } else {
    data::Dataset dataset(ws.data_dir, ws.recipe.connectivity);
    const auto selection =
        search(dataset.load_episodes(options.lambda_split), options.lambda_split);
    eval::Evaluator evaluator(*ws.graphs, selection.episodes,
                              dataset.split_path(options.lambda_split));
    auto [lambda, sweep] = choose_lambda(selection, evaluator, lambda_grid(options));
    out.lambda = lambda;
    out.choice["lambda_source"] = "chosen on " + options.lambda_split + " by SR (ties: NE)";
    out.choice["lambda_split"] = options.lambda_split;
    out.choice["sweep"] = sweep;
  }
  out.choice["lambda"] = out.lambda;
  const auto reported = search(episodes, split);
  out.choice["sigma_speaker"] = reported.sigma_speaker;
  out.choice["sigma_follower"] = reported.sigma_follower;
  out.results = choose_routes(reported, out.lambda, options.physical_traversal);
  out.graphs = ws.graphs;
  out.checkpoint_path = follower_run.checkpoint_path;
  out.checkpoint_iteration = follower_run.checkpoint_iteration;
  return out;
}

}  // namespace vln::decode
