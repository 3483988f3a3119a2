// vln_eval: score a results file, run a reference agent and score it, or (through
// vln_eval_full) decode a trained run and draw scored episodes. Every producer of trajectories
// hands a std::vector<vln::eval::AgentResult> to one scoring path (`results` in run() below).
#include "eval_cli.hpp"

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <future>
#include <iostream>
#include <optional>

#include "common/cli_main.hpp"
#include "common/cli_numbers.hpp"
#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/data/dataset.hpp"
#include "vln/data/generated_instructions.hpp"
#include "vln/eval/bleu.hpp"
#include "vln/eval/metrics.hpp"
#include "vln/eval/reference_agents.hpp"
#include "vln/eval/report.hpp"
#include "vln/eval/results.hpp"
#include "vln/graph/nav_graph.hpp"

namespace vln::tools {

namespace {

struct Options {
  std::string results_file;
  std::string agent;
  std::string seed = "0";  ///< text: converted strictly (common/cli_numbers.hpp)
  int teacher_steps = 20;
  std::string action_space = "low-level";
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
  std::string run_dir;
  std::string checkpoint;
  std::string ablate;
  std::string instructions_file;
  std::string decode = "greedy";
  int beam = 10;
  std::string speaker_run, search = "state_factored", lambda_split = "val_seen";
  std::optional<double> lambda;
  bool select_on_reported_split = false, physical_traversal = false;
  bool run_writes_instructions = false;  ///< --run is a speaker's (its agent kind says)
  /// --run with a --data that is not the run's own dataset: that dataset (its recipe's
  /// data.dir), else "". Such results are not the run's on the split: they go only to --out.
  std::string other_than_run_dataset;
};

// The results-file tag of the decoding asked for: "" (greedy), "beam10", ..., and for
// pragmatic decoding "pragmatic_<search><K>[_physical]".
std::string decoding_tag(const Options& opt) {
  if (opt.decode != "pragmatic") return eval::decoding_tag(opt.decode, opt.beam);
  return "pragmatic_" + eval::decoding_tag(opt.search, opt.beam) +
         (opt.physical_traversal ? "_physical" : "");
}

// Replaces this process by vln_eval_full (beside this executable) with the same arguments;
// returns only if that fails, with a DataError saying why.
void exec_full(int argc, char** argv, const std::string& why) {
  std::error_code ec;
  const auto self = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec)
    throw DataError("/proc/self/exe", "", why,
                    "cannot find this executable's directory (" + ec.message() + "), where " +
                        kEvalFullName + " is expected");
  const std::string full = (self.parent_path() / kEvalFullName).string();
  std::vector<char*> args(argv, argv + argc);
  args[0] = const_cast<char*>(full.c_str());
  args.push_back(nullptr);
  std::cout.flush();
  std::cerr.flush();
  ::execv(full.c_str(), args.data());
  throw DataError(full, "", why,
                  std::string("cannot start ") + kEvalFullName + " (" + std::strerror(errno) +
                      "): " + why + " is carried out by " + kEvalFullName +
                      ", built and installed beside vln_eval");
}

// The same dataset directory, however spelled.
bool same_dataset(const std::string& a, const std::string& b) {
  std::error_code error_a, error_b;
  const auto canonical_a = std::filesystem::weakly_canonical(a, error_a);
  const auto canonical_b = std::filesystem::weakly_canonical(b, error_b);
  return error_a || error_b ? a == b : canonical_a == canonical_b;
}

// Where --run writes its results inside the run (eval::run_results_path: named by checkpoint and
// decoding).
// A checkpoint outside the run has no name there: "" with --out (the results go only there),
// else a DataError.
std::string run_results_path(const Options& opt) {
  if (!opt.other_than_run_dataset.empty()) {
    if (!opt.out_file.empty()) return "";
    throw DataError(opt.data_dir, "", "--data",
                    "is not the dataset the run " + opt.run_dir + " was trained on (" +
                        opt.other_than_run_dataset +
                        "): its results would replace the run's own "
                        "results_" +
                        opt.split + ".json; give --out FILE to write them elsewhere");
  }
  if (auto path = eval::run_results_path(opt.run_dir, opt.split, opt.checkpoint, opt.ablate,
                                         decoding_tag(opt)))
    return *path;
  if (!opt.out_file.empty()) return "";
  throw DataError(opt.checkpoint, "", "--checkpoint",
                  "is not a checkpoint of the run " + opt.run_dir +
                      ": its results would be taken for that run's; give --out FILE to write "
                      "them elsewhere");
}

RunRequest run_request(const Options& opt) {
  RunRequest r;
  r.run_dir = opt.run_dir;
  r.checkpoint = opt.checkpoint;
  r.ablate = opt.ablate;
  r.data_dir = opt.data_dir;
  r.connectivity_dir = opt.connectivity_dir;
  r.decode = opt.decode;
  r.beam = opt.beam;
  r.split = opt.split;
  r.speaker_run = opt.speaker_run;
  r.search = opt.search;
  r.lambda = opt.lambda;
  r.lambda_split = opt.lambda_split;
  r.select_on_reported_split = opt.select_on_reported_split;
  r.physical_traversal = opt.physical_traversal;
  return r;
}

// --run on a speaker run: its instructions for the split (written into the run) and their BLEU.
int describe_run(const Options& opt, const EvalExtensions& ext) {
  if (opt.decode != "greedy" && opt.decode != "beam")
    throw DataError("--decode", opt.decode, "--decode",
                    "a speaker run decodes instructions greedily or with beam search");
  if (!opt.other_than_run_dataset.empty())
    throw DataError(opt.data_dir, "", "--data",
                    "is not the dataset the speaker run " + opt.run_dir + " was trained on (" +
                        opt.other_than_run_dataset +
                        "): its instructions would replace the run's own");
  const SpeakerScore scored = ext.describe(run_request(opt));
  VLN_INFO("checkpoint " << scored.checkpoint_path << " (iteration " << scored.checkpoint_iteration
                         << "); instructions written to " << scored.instructions_path << " and "
                         << scored.r2r_path);
  if (opt.json)
    std::cout << eval::format_instruction_json(scored.score);
  else
    std::cout << "instructions: " << scored.instructions_path << "\n"
              << opt.split << ": " << eval::format_instruction_table(scored.score);
  return 0;
}

// Decodes --run on `episodes` (vln_eval_full with LibTorch) and writes the results into the run
// (run_results_path), or only to --out for a checkpoint from elsewhere.
std::vector<eval::AgentResult> decode_run(const Options& opt, const EvalExtensions& ext,
                                          const std::vector<data::Episode>& episodes,
                                          std::shared_ptr<const graph::NavGraphSet>& graphs,
                                          std::string& source) {
  const std::string in_run = run_results_path(opt);  // before decoding: refuse early
  RunDecode decoded = ext.decode(run_request(opt), episodes);
  graphs = decoded.graphs;
  source = in_run.empty() ? opt.out_file : in_run;
  if (!in_run.empty()) io::write_file_atomic(in_run, eval::write_results(decoded.results));
  if (!decoded.choice_json.empty()) {  // pragmatic: what lambda was chosen, and on what
    const std::string choice = (in_run.empty() ? opt.out_file : in_run) + ".pragmatic.json";
    io::write_file_atomic(choice, decoded.choice_json);
    VLN_INFO("pragmatic choice (lambda, sweep, runs) written to " << choice);
  }
  VLN_INFO(
      "checkpoint " << decoded.checkpoint_path << " (iteration " << decoded.checkpoint_iteration
                    << "); results "
                    << (in_run.empty() ? "go to --out " + opt.out_file : "written to " + in_run));
  return std::move(decoded.results);
}

// Parsing a results file is half of scoring one (2,349 val_unseen trajectories); it runs on a
// second core while the split and its graphs load.
std::future<std::vector<eval::AgentResult>> read_results_async(const std::string& path) {
  if (path.empty()) return {};
  return std::async(std::launch::async, [path] { return eval::read_results(path); });
}

// --instructions: BLEU of a speaker's generated instructions on the split (eval_speaker.py).
int score_instructions(const Options& opt) {
  auto generated = data::read_generated_instructions(opt.instructions_file);
  data::Dataset dataset(opt.data_dir, opt.connectivity_dir);
  const std::string split_path = dataset.split_path(opt.split);
  const auto episodes = data::expand_episodes(data::read_r2r(split_path));
  const eval::InstructionScore score =
      eval::score_instructions(episodes, generated, opt.instructions_file, split_path);
  if (opt.json)
    std::cout << eval::format_instruction_json(score);
  else
    std::cout << "instructions: " << opt.instructions_file << "\n"
              << opt.split << ": " << eval::format_instruction_table(score);
  return 0;
}

int run(const Options& opt, const EvalExtensions& ext) {
  if (!opt.instructions_file.empty()) return score_instructions(opt);
  if (!opt.run_dir.empty() && opt.run_writes_instructions) return describe_run(opt, ext);
  auto pending_results = read_results_async(opt.results_file);
  data::Dataset dataset(opt.data_dir, opt.connectivity_dir);
  const std::string split_path = dataset.split_path(opt.split);
  // Through the dataset, so an entry whose scan has no graph is blamed on the split file.
  std::vector<data::Episode> episodes = dataset.load_episodes(opt.split);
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
    for (const auto& e : episodes) graphs().scan_for(e.scan, split_path, e.instr_id);
    results = pending_results.get();
    source = opt.results_file;
  } else if (!opt.agent.empty()) {
    if (opt.agent == "shortest")
      results = eval::shortest_agent(episodes, graphs());
    else if (opt.agent == "stop")
      results = eval::stop_agent(episodes);
    else if (opt.agent == "teacher" && opt.action_space == "panoramic")
      results = eval::panoramic_teacher_agent(episodes, graphs(), opt.teacher_steps);
    else if (opt.agent == "teacher")
      results = eval::teacher_agent(episodes, graphs(), opt.teacher_steps);
    else
      results = eval::random_agent(episodes, graphs(), tools::parse_u64(opt.seed, "--seed"));
    source = opt.agent + (opt.action_space == "panoramic" ? " (panoramic) agent" : " agent");
  } else {
    results = decode_run(opt, ext, episodes, graph_set, source);
  }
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
  if (!opt.draw_dir.empty())
    ext.draw({opt.draw_dir, opt.draw_count}, evaluator, report, results, graphs());
  if (opt.json)
    std::cout << eval::format_json(report, true);
  else
    std::cout << "results: " << source << "\n" << eval::format_table(report);
  return 0;
}

// The command line's options that others refer to (excludes, needs, counts).
struct OptionHandles {
  CLI::Option *results = nullptr, *agent = nullptr, *out = nullptr, *jumps = nullptr,
              *all = nullptr, *draw = nullptr, *action_space = nullptr;
};

constexpr const char* kDescription =
    "vln_eval - score R2R results files exactly as the official evaluation (NE, OSR, SR, SPL, "
    "TL, steps, nDTW, SDTW, CLS), run a reference agent and score it, or decode a trained run "
    "(--run) and score it.\n\n"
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
    "Generated instructions (--instructions FILE): a speaker's output in Speaker-Follower's "
    "format, {\"<instr_id>\": {\"words\": [...]}, ...}, one instruction per path (under one "
    "or every instr_id of the path); every path of the split needs one. Scored as its "
    "eval_speaker.py does: corpus BLEU-4 with multi-bleu.perl's rules against the path's "
    "first 3 instructions (R2R tokenizer), paths with fewer than 3 skipped; prints bleu and "
    "unpenalized_bleu x100.\n\n"
    "Two executables, one command line: vln_eval scores without loading LibTorch or OpenCV "
    "(milliseconds per call); for --run (LibTorch) and --draw (OpenCV) it hands the same "
    "arguments on to vln_eval_full, installed beside it.\n\n"
    "Exit codes: 0 ok, 2 usage or data error, 1 internal error.";

// What to score and how: results files, reference agents, the dataset, the output and pictures.
OptionHandles add_scoring_options(CLI::App& app, Options& opt) {
  OptionHandles h;
  h.results = app.add_option("--results", opt.results_file, "results JSON file to score")
                  ->check(CLI::ExistingFile);
  h.agent = app.add_option("--agent", opt.agent,
                           "run a reference agent instead: shortest (graph shortest path), "
                           "stop (stays at the start), random (MatterSim RandomAgent), "
                           "teacher (the Seq2Seq low-level teacher acted out: forward = "
                           "navigable index 1, --teacher-steps actions at most; the "
                           "ceiling of a perfect imitator)")
                ->check(CLI::IsMember({"shortest", "stop", "random", "teacher"}));
  h.results->excludes(h.agent);
  app.add_option("--seed", opt.seed, "seed of the random agent, 0..18446744073709551615")
      ->capture_default_str();
  app.add_option("--teacher-steps", opt.teacher_steps,
                 "episode budget of the teacher agent: low-level actions (the Seq2Seq recipes' "
                 "train.max_episode_len) or, with --action-space panoramic, panoramic decisions "
                 "(EnvDrop's maxAction)")
      ->check(CLI::Range(0, 1000))
      ->capture_default_str();
  h.action_space =
      app.add_option("--action-space", opt.action_space,
                     "action space of --agent teacher: low-level (the Seq2Seq teacher) or "
                     "panoramic (EnvDrop's candidate teacher: the next viewpoint on the shortest "
                     "path, reached by make_equiv_action's turns and move; the trajectory has "
                     "one entry per low-level action, as EnvDrop records it)")
          ->check(CLI::IsMember({"low-level", "panoramic"}))
          ->capture_default_str();
  app.add_option("--split", opt.split, "split name: R2R_<split>.json")->capture_default_str();
  app.add_option("--data", opt.data_dir,
                 "dataset directory (with --run: the run's dataset unless given; another one "
                 "only with --out, so its results never replace the run's own)")
      ->capture_default_str();
  app.add_option("--connectivity", opt.connectivity_dir,
                 "connectivity directory (scans.txt + <scan>_connectivity.json)");
  h.out =
      app.add_option("--out", opt.out_file,
                     "write the results file here (with --run also into the run directory, unless "
                     "the checkpoint is not the run's)");
  app.add_flag("--json", opt.json, "print every aggregate and per-episode value as JSON");
  h.jumps = app.add_flag(
      "--allow-jumps", opt.allow_jumps,
      "do not require consecutive viewpoints to be graph neighbours (SF/EnvDrop do not "
      "check)");
  h.all =
      app.add_flag("--all-instructions", opt.all_instructions,
                   "score every instruction of the split (the convention of later code bases), not "
                   "only <path_id>_0..2 as the official eval.py; the report names the rule used");
  h.draw = app.add_option(
      "--draw", opt.draw_dir,
      "also draw the first --draw-count scored episodes (split order) as pictures "
      "DIR/<instr_id>.png: the graph from above, the reference path, the trajectory, "
      "the 3 m success ring and the instruction");
  app.add_option("--draw-count", opt.draw_count, "episodes to draw with --draw")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  app.add_option("--log-level", opt.log_level, "debug|info|warn|error|off")->capture_default_str();
  return h;
}

// --run and how to decode it; --instructions.
void add_run_options(CLI::App& app, Options& opt, const OptionHandles& h) {
  auto* run_opt = app.add_option("--run", opt.run_dir,
                                 "decode a trained run directory runs/NAME on --split (greedily "
                                 "unless --decode) and score it (results go into the run "
                                 "directory, named by checkpoint and decoding)");
  app.add_option("--checkpoint", opt.checkpoint,
                 "with --run: best (best_val_unseen, the default; results_<split>.json), last "
                 "(results_<split>_last.json), or a checkpoint file (inside the run: "
                 "results_<split>_checkpoint_<name>.json; from elsewhere: only with --out)")
      ->needs(run_opt);
  run_opt->excludes(h.results)->excludes(h.agent);
  auto* instructions_opt =
      app.add_option("--instructions", opt.instructions_file,
                     "score a generated-instructions file (a speaker's output) instead: BLEU "
                     "against the split's instructions, as Speaker-Follower's eval_speaker.py")
          ->check(CLI::ExistingFile);
  // Trajectory options mean nothing for instructions.
  for (CLI::Option* other : {h.results, h.agent, run_opt, h.out, h.draw, h.jumps, h.all})
    instructions_opt->excludes(other);
  app.add_option("--ablate", opt.ablate,
                 "with --run: decode with the view features zeroed (vision) or the instruction "
                 "emptied (language) at test time only, to see how much the trained policy leans "
                 "on that input; results go to results_<split>_no_<input>.json")
      ->check(CLI::IsMember({"vision", "language"}))
      ->needs(run_opt);
  auto* decode_opt =
      app.add_option("--decode", opt.decode,
                     "with --run: greedy (argmax rollout; results_<split>.json), beam (beam "
                     "search of width --beam, the top-scoring completed route; "
                     "results_<split>_beam<K>.json) or state_factored (best-first search keeping "
                     "one hypothesis per world state until --beam routes completed, digest 5.5; "
                     "results_<split>_state_factored<K>.json), all three the follower's; or "
                     "pragmatic (Speaker-Follower's pragmatic inference: the --search "
                     "candidates rescored with the --speaker run, lambda chosen on "
                     "--lambda-split; results_<split>_pragmatic_<search><K>.json beside "
                     "<results>.pragmatic.json). seq2seq decodes greedily only; a speaker run "
                     "greedy or beam (its instructions, scored by BLEU). EnvDrop's listener: "
                     "greedy, beam, or beam_submit (beam search whose hypotheses never revisit "
                     "a viewpoint, the reference's --submit; results_<split>_beam_submit<K>.json)")
          ->check(CLI::IsMember({"greedy", "beam", "beam_submit", "state_factored", "pragmatic"}))
          ->needs(run_opt)
          ->capture_default_str();
  app.add_option("--beam", opt.beam,
                 "with --decode beam|state_factored: the beam size K (completed routes searched "
                 "for; the reference uses 10 for beam, 40 for state_factored)")
      ->check(CLI::Range(1, 1000))
      ->needs(decode_opt)
      ->capture_default_str();
  auto* speaker_opt = app.add_option("--speaker", opt.speaker_run,
                                     "with --decode pragmatic: the speaker run (agent.kind "
                                     "speaker, or envdrop_speaker for an "
                                     "envdrop listener) that scores "
                                     "s_S = log P(instruction | route) of every candidate")
                          ->needs(decode_opt);
  app.add_option("--search", opt.search,
                 "with --decode pragmatic: the follower's candidate search (K = --beam; the "
                 "reference: state_factored, 40)")
      ->check(CLI::IsMember({"beam", "state_factored"}))
      ->needs(speaker_opt)
      ->capture_default_str();
  auto* lambda_opt =
      app.add_option("--lambda", opt.lambda,
                     "with --decode pragmatic: a fixed lambda in [0, 1] of lambda s_S/sigma_S + "
                     "(1 - lambda) s_F/sigma_F (default: chosen on --lambda-split)")
          ->check(CLI::Range(0.0, 1.0))
          ->needs(speaker_opt);
  app.add_option("--lambda-split", opt.lambda_split,
                 "with --decode pragmatic: the split lambda is chosen on (0, 0.05, ..., 1 by "
                 "SR, ties by NE); never the reported --split unless "
                 "--select-on-reported-split")
      ->needs(speaker_opt)
      ->excludes(lambda_opt)
      ->capture_default_str();
  app.add_flag("--select-on-reported-split", opt.select_on_reported_split,
               "allow --lambda-split to equal --split (the reference's practice; say so when "
               "you report it)")
      ->needs(speaker_opt);
  app.add_flag("--physical-traversal", opt.physical_traversal,
               "with --decode pragmatic: the trajectory is every state the search visited, in "
               "order (what the leaderboard requires; TL is the whole search's walk)")
      ->needs(speaker_opt);
}

int checked_run(const CLI::App& app, Options& opt, const OptionHandles& h,
                const EvalExtensions& ext, int argc, char** argv) {
  log::set_level(log::parse_level(opt.log_level, "--log-level"));
  const bool have_input = !opt.results_file.empty() || !opt.agent.empty() || !opt.run_dir.empty() ||
                          !opt.instructions_file.empty();
  if (ext.hand_on_to_full && !opt.run_dir.empty()) exec_full(argc, argv, "--run");
  if (ext.hand_on_to_full && !opt.draw_dir.empty()) exec_full(argc, argv, "--draw");
  if (!opt.run_dir.empty() && !ext.decode)
    throw DataError(opt.run_dir, "", "--run",
                    "this build has no LibTorch (VLN_WITH_TORCH=OFF): trained runs cannot be "
                    "decoded");
  if (!opt.run_dir.empty()) {
    const RunDataset trained_on = ext.run_dataset(opt.run_dir);
    opt.run_writes_instructions = trained_on.writes_instructions;
    if (app.count("--data") == 0) {  // a run knows its dataset: default to its recipe's
      opt.data_dir = trained_on.data_dir;
      if (app.count("--connectivity") == 0) opt.connectivity_dir = trained_on.connectivity_dir;
    } else if (!same_dataset(opt.data_dir, trained_on.data_dir)) {
      opt.other_than_run_dataset = trained_on.data_dir;
    }
  }
  if (opt.decode == "pragmatic" && opt.speaker_run.empty())
    throw DataError("--decode", "pragmatic", "--speaker",
                    "pragmatic inference rescores with a speaker: give --speaker RUN");
  if (app.count("--beam") > 0 && opt.decode == "greedy")
    throw DataError("--beam", "", "beam", "applies to --decode beam|state_factored only");
  if (h.action_space->count() > 0 && opt.agent != "teacher")
    throw DataError("--action-space", "", "action-space", "applies to --agent teacher only");
  if (!have_input) {
    std::cerr << "vln_eval: give --results FILE, --agent shortest|stop|random|teacher, --run "
                 "DIR or --instructions FILE (see --help)\n";
    return 2;
  }
  return run(opt, ext);
}

}  // namespace

int run_vln_eval(int argc, char** argv, const EvalExtensions& ext) {
  CLI::App app{kDescription, "vln_eval"};
  Options opt;
  const OptionHandles handles = add_scoring_options(app, opt);
  add_run_options(app, opt, handles);
  return parse_and_run(app, argc, argv, "vln_eval",
                       [&] { return checked_run(app, opt, handles, ext, argc, argv); });
}

}  // namespace vln::tools
