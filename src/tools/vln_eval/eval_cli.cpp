// vln_eval: score a results file, or run a reference agent and score it.
//
// Extension point for trained agents: when the train module is built, CMake defines
// VLN_HAVE_TRAIN and links vln::train. The train engineer adds, in the marked block below,
//   --run runs/NAME [--checkpoint FILE]
// which rolls the checkpointed agent out on --split and hands the resulting
// std::vector<vln::eval::AgentResult> to the same scoring path as --results and --agent
// (`results` below), so every producer of trajectories is scored by one code path.
#include "eval_cli.hpp"

#include <CLI/CLI.hpp>
#include <iomanip>
#include <iostream>
#include <optional>
#include <sstream>
#include <unordered_map>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/json.hpp"
#include "vln/core/log.hpp"
#include "vln/data/dataset.hpp"
#include "vln/eval/metrics.hpp"
#include "vln/eval/reference_agents.hpp"
#include "vln/eval/report.hpp"
#include "vln/eval/results.hpp"
#include "vln/graph/nav_graph.hpp"
#include "vln/viz/pictures.hpp"
#ifdef VLN_HAVE_TRAIN
#include "vln/train/trainer.hpp"
#endif

#include "common/cli_main.hpp"

namespace vln::tools {

namespace {

struct Options {
  std::string results_file;
  std::string agent;
  std::uint64_t seed = 0;
  int teacher_steps = 20;
  std::string split = "val_unseen";
  std::string data_dir = "data/synthetic_small";
  std::string connectivity_dir;
  std::string out_file;
  bool json = false;
  bool allow_jumps = false;
  bool all_instructions = false;
  std::string draw_dir;
  int draw_count = 8;
  std::string log_level = "info";
#ifdef VLN_HAVE_TRAIN
  std::string run_dir;
  std::string checkpoint;
  std::string ablate;
#endif
};

// Pictures of the first --draw-count scored episodes (split order) into --draw DIR.
void draw_episodes(const Options& opt, const eval::Evaluator& evaluator,
                   const eval::EvalReport& report, const std::vector<eval::AgentResult>& results,
                   const graph::NavGraphSet& graphs) {
  io::ensure_writable_dir(opt.draw_dir);
  std::unordered_map<std::string, const eval::AgentResult*> by_id;
  for (const auto& r : results) by_id.emplace(r.instr_id, &r);
  const std::size_t n = std::min(report.episodes.size(), static_cast<std::size_t>(opt.draw_count));
  for (std::size_t i = 0; i < n; ++i) {
    const auto& score = report.episodes[i];
    const auto& episode = evaluator.episodes()[score.episode_index];
    std::ostringstream head;
    head << std::fixed << std::setprecision(2) << score.instr_id << " | scan " << score.scan
         << " | NE " << score.nav_error << " m | " << (score.success ? "success" : "failure")
         << (!score.success && score.oracle_success ? " (passed within 3 m)" : "") << " | TL "
         << score.trajectory_length << " m | steps " << score.steps;
    const std::vector<std::string> caption{head.str(), episode.instruction};
    viz::write_trajectory_png(opt.draw_dir + "/" + score.instr_id + ".png",
                              graphs.scan(episode.scan), episode,
                              by_id.at(score.instr_id)->trajectory, caption);
  }
  VLN_INFO("drew " << n << " episodes into " << opt.draw_dir);
}

int run(const Options& opt) {
  data::Dataset dataset(opt.data_dir, opt.connectivity_dir);
  const std::string split_path = dataset.split_path(opt.split);
  std::vector<data::Episode> episodes = data::expand_episodes(data::read_r2r(split_path));
  // A trained run decodes on graphs of its own and hands them on; everything else reads them here.
  std::shared_ptr<const graph::NavGraphSet> graph_set;
  auto graphs = [&]() -> const graph::NavGraphSet& {
    if (!graph_set)
      graph_set = std::make_shared<const graph::NavGraphSet>(dataset.connectivity_dir());
    return *graph_set;
  };

  std::vector<eval::AgentResult> results;
  std::string source;
  if (!opt.results_file.empty()) {
    results = eval::read_results(opt.results_file);
    source = opt.results_file;
  } else if (!opt.agent.empty()) {
    if (opt.agent == "shortest")
      results = eval::shortest_agent(episodes, graphs());
    else if (opt.agent == "stop")
      results = eval::stop_agent(episodes);
    else if (opt.agent == "teacher")
      results = eval::teacher_agent(episodes, graphs(), opt.teacher_steps);
    else
      results = eval::random_agent(episodes, graphs(), opt.seed);
    source = opt.agent + " agent";
  }
#ifdef VLN_HAVE_TRAIN
  else if (!opt.run_dir.empty()) {
    // ---- extension point (train engineer): roll out opt.run_dir / opt.checkpoint on
    // `episodes` and fill `results` and `source`. ----
    // Greedy decoding with the run's checkpoint (best_val_unseen by default); features and
    // graphs come from --data/--connectivity. The results file goes into the run dir.
    auto decoded = train::decode_run(opt.run_dir, episodes, opt.checkpoint, opt.data_dir,
                                     opt.connectivity_dir, true, opt.ablate);
    results = std::move(decoded.results);
    graph_set = decoded.graphs;
    source = opt.run_dir + "/" + train::results_file_name(opt.split, opt.ablate);
    io::write_file_atomic(source, eval::write_results(results));
    VLN_INFO("checkpoint " << decoded.checkpoint_path << " (iteration "
                           << decoded.checkpoint_iteration << "); results written to " << source);
  }
#endif
  if (!opt.out_file.empty()) {
    io::write_file_atomic(opt.out_file, eval::write_results(results));
    VLN_INFO("wrote " << results.size() << " trajectories to " << opt.out_file);
  }
  bool has_goals = false;
  for (const auto& e : episodes) has_goals = has_goals || e.path.size() >= 2;
  if (!has_goals) {
    // R2R test: only start viewpoints are public; results can be written, not scored.
    if (opt.out_file.empty())
      throw DataError(split_path, "", "path",
                      "split '" + opt.split +
                          "' has no goal viewpoints (like R2R test) and cannot "
                          "be scored; use --out to write the results for submission");
    std::cerr << "vln_eval: split '" << opt.split
              << "' has no goals; results written, not scored\n";
    return 0;
  }
  eval::Evaluator evaluator(graphs(), std::move(episodes), split_path);
  eval::EvalOptions eval_options;
  eval_options.require_edges = !opt.allow_jumps;
  eval_options.instructions =
      opt.all_instructions ? eval::InstructionRule::kAll : eval::InstructionRule::kOfficial;
  eval::EvalReport report = evaluator.evaluate(results, source, eval_options);
  if (!opt.draw_dir.empty()) draw_episodes(opt, evaluator, report, results, graphs());
  if (opt.json)
    std::cout << eval::format_json(report, true);
  else
    std::cout << "results: " << source << "\n" << eval::format_table(report);
  return 0;
}

}  // namespace

int run_vln_eval(int argc, char** argv) {
  CLI::App app{
      "vln_eval - score R2R results files exactly as the official evaluation (NE, OSR, SR, SPL, "
      "TL, steps, nDTW, SDTW, CLS), or run a reference agent and score it.\n\n"
      "Datasets: --data is a dataset directory (R2R_<split>.json, connectivity/, features/), "
      "by default data/synthetic_small, the embedded synthetic world the quickstart builds. For "
      "the real benchmark:\n"
      "  vln_eval --results FILE --split val_unseen --data ../shared/data/r2r "
      "--connectivity ../shared/data/connectivity\n"
      "(R2R files are also found in <data>/r2r/, and connectivity defaults to <data>/connectivity "
      "or, if that is absent, <data>/../connectivity).\n\n"
      "Results files: [{\"instr_id\": \"<path_id>_<k>\", \"trajectory\": [[viewpoint, heading, "
      "elevation], ...]}], first entry = the start. As the official R2R eval.py, the instr_ids "
      "<path_id>_0..2 of each path are scored and must be present; other instructions of the split "
      "(val_seen path 757 has a fourth) are ignored with a warning, unless --all-instructions. "
      "Other extra ids are ignored with a warning; a duplicated id is scored once (first entry). "
      "Trajectories must move along graph edges (repeats are fine) unless --allow-jumps.\n\n"
      "Exit codes: 0 ok, 2 usage or data error, 1 internal error."};
  Options opt;
  auto* results_opt = app.add_option("--results", opt.results_file, "results JSON file to score")
                          ->check(CLI::ExistingFile);
  auto* agent_opt = app.add_option("--agent", opt.agent,
                                   "run a reference agent instead: shortest (graph shortest path), "
                                   "stop (stays at the start), random (MatterSim RandomAgent), "
                                   "teacher (the Seq2Seq low-level teacher acted out: forward = "
                                   "navigable index 1, --teacher-steps actions at most; the "
                                   "ceiling of a perfect imitator)")
                        ->check(CLI::IsMember({"shortest", "stop", "random", "teacher"}));
  results_opt->excludes(agent_opt);
  app.add_option("--seed", opt.seed, "seed of the random agent")->capture_default_str();
  app.add_option("--teacher-steps", opt.teacher_steps,
                 "episode budget of the teacher agent (the Seq2Seq recipes' train.max_episode_len)")
      ->check(CLI::Range(0, 1000))
      ->capture_default_str();
  app.add_option("--split", opt.split, "split name: R2R_<split>.json")->capture_default_str();
  app.add_option("--data", opt.data_dir,
                 "dataset directory (with --run: the run's dataset unless given)")
      ->capture_default_str();
  app.add_option("--connectivity", opt.connectivity_dir,
                 "connectivity directory (scans.txt + <scan>_connectivity.json)");
  app.add_option("--out", opt.out_file, "write the (agent's) results file here");
  app.add_flag("--json", opt.json, "print every aggregate and per-episode value as JSON");
  app.add_flag("--allow-jumps", opt.allow_jumps,
               "do not require consecutive viewpoints to be graph neighbours (SF/EnvDrop do not "
               "check)");
  app.add_flag("--all-instructions", opt.all_instructions,
               "score every instruction of the split (the convention of later code bases), not "
               "only <path_id>_0..2 as the official eval.py; the report names the rule used");
  app.add_option("--draw", opt.draw_dir,
                 "also draw the first --draw-count scored episodes (split order) as pictures "
                 "DIR/<instr_id>.png: the graph from above, the reference path, the trajectory, "
                 "the 3 m success ring and the instruction");
  app.add_option("--draw-count", opt.draw_count, "episodes to draw with --draw")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  app.add_option("--log-level", opt.log_level, "debug|info|warn|error|off")->capture_default_str();
#ifdef VLN_HAVE_TRAIN
  // ---- extension point (train engineer): trained agents ----
  auto* run_opt = app.add_option("--run", opt.run_dir, "score a trained run directory runs/NAME");
  app.add_option("--checkpoint", opt.checkpoint,
                 "best (best_val_unseen, the default), last, or a checkpoint file");
  run_opt->excludes(results_opt)->excludes(agent_opt);
  app.add_option("--ablate", opt.ablate,
                 "with --run: decode with the view features zeroed (vision) or the instruction "
                 "emptied (language) at test time only, to see how much the trained policy leans "
                 "on that input; results go to results_<split>_no_<input>.json")
      ->check(CLI::IsMember({"vision", "language"}))
      ->needs(run_opt);
#endif
  return vln::tools::parse_and_run(app, argc, argv, "vln_eval", [&]() -> int {
    log::set_level(log::parse_level(opt.log_level, "--log-level"));
    bool have_input = !opt.results_file.empty() || !opt.agent.empty();
#ifdef VLN_HAVE_TRAIN
    have_input = have_input || !opt.run_dir.empty();
    if (!opt.run_dir.empty() && app.count("--data") == 0) {
      // A run knows its dataset: default --data/--connectivity to the run's resolved recipe.
      const std::string recipe_path = opt.run_dir + "/recipe.json";
      const auto recipe = io::read_json(recipe_path);
      const json::Context ctx{recipe_path, ""};
      const auto data = json::get<nlohmann::json>(recipe, "data", ctx, "an object");
      const json::Context data_ctx{recipe_path, "data"};
      opt.data_dir = json::get<std::string>(data, "dir", data_ctx, "a string");
      if (app.count("--connectivity") == 0 && data.contains("connectivity"))
        opt.connectivity_dir = json::get<std::string>(data, "connectivity", data_ctx, "a string");
    }
#endif
    if (!have_input) {
      std::cerr
          << "vln_eval: give --results FILE or --agent shortest|stop|random|teacher (see --help)\n";
      return 2;
    }
    return run(opt);
  });
}

}  // namespace vln::tools
