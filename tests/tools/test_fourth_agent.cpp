// A fourth agent defined here, in the test tree, and registered with agents::register_agent:
// vln_train trains and resumes it, vln_eval decodes and scores it, pragmatic inference reranks
// its routes with its speaker, and vln_import imports its weights - each through the tool's own
// command line (run_vln_train, run_vln_eval, run_vln_import: what the executables' main calls),
// with no line of train/ or tools/ naming it.
//
// toy_walker walks the first ceil(sigmoid(reach) x L) viewpoints of an episode's reference path
// (L viewpoints); training raises `reach`, so a trained walker walks the whole path (SR 1) where
// an untrained one (reach 0) stops half-way. Its search proposes two routes: stay at the start
// (listener score 0) and the whole path (-1). toy_writer "writes" one fixed instruction for
// every route and scores routes that move above one that stays: pragmatic inference with it
// picks the whole path.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "../common/tiny_world.hpp"
#include "../common/torch_save_bytes.hpp"
#include "vln/agents/agent.hpp"
#include "vln/agents/registry.hpp"
#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/data/dataset.hpp"
#include "vln/data/generated_instructions.hpp"
#include "vln/eval/bleu.hpp"
#include "vln/eval/results.hpp"
#include "vln_eval/extensions.hpp"
#include "vln_import/import_cli.hpp"
#include "vln_train/train_cli.hpp"

namespace fs = std::filesystem;
using namespace vln;
using nlohmann::json;

namespace {

const std::vector<std::string> kFixedInstruction = {"walk", "to", "the", "end", "and", "stop"};

struct WalkerNet : torch::nn::Module {
  torch::Tensor reach = register_parameter("reach", torch::zeros({1}));
};
struct WriterNet : torch::nn::Module {
  torch::Tensor fluency = register_parameter("fluency", torch::zeros({1}));
};

std::vector<data::TrajectoryPoint> walk(const data::Episode& e, std::size_t viewpoints) {
  std::vector<data::TrajectoryPoint> out;
  for (std::size_t i = 0; i < viewpoints; ++i) out.push_back({e.path[i], e.heading, 0.0});
  return out;
}

void refuse_search(const agents::DecodeOptions& options, const std::string& kind) {
  if (options.mode != "greedy")
    throw DataError("--decode", "", "--decode", kind + " decodes greedily only");
}

// What both toys share: one network, its optimiser, a signature of the data and the kind.
template <class Net>
class ToyAgent : public agents::Agent {
 public:
  ToyAgent(const agents::Workspace& ws, torch::Device device, std::string module_name)
      : ws_(ws), module_name_(std::move(module_name)) {
    net_->to(device);
    optimizer_ = agents::make_optimizer(ws.recipe, net_->parameters());
  }
  std::vector<agents::NamedModule> modules() override { return {{module_name_, net_.get()}}; }
  std::vector<agents::NamedOptimizer> optimizers() override {
    return {{"optimizer", optimizer_.get()}};
  }
  json signature() const override {
    json s = ws_.data_signature();
    s["agent"] = kind();
    return s;
  }

 protected:
  const agents::Workspace& ws_;
  const std::string module_name_;
  std::shared_ptr<Net> net_ = std::make_shared<Net>();
  std::unique_ptr<torch::optim::Optimizer> optimizer_;
};

class ToyWalker : public ToyAgent<WalkerNet>,
                  public agents::RouteProposer,
                  public agents::ReferenceWeights {
 public:
  ToyWalker(const agents::Workspace& ws, torch::Device device) : ToyAgent(ws, device, "walker") {}
  std::string kind() const override { return "toy_walker"; }

  agents::StepLosses train_step(const std::vector<const data::Episode*>& episodes, bool) override {
    agents::StepLosses out;
    out.total = -torch::log_sigmoid(net_->reach).sum();
    out.terms = {{"reach", out.total}};
    out.stats["episodes"] = episodes.size();
    return out;
  }
  std::vector<eval::AgentResult> decode(const std::vector<const data::Episode*>& episodes,
                                        const agents::DecodeOptions& options) override {
    refuse_search(options, kind());
    const double fraction = 1.0 / (1.0 + std::exp(-net_->reach.item<double>()));
    std::vector<eval::AgentResult> out;
    for (const auto* e : episodes) {
      const auto n = static_cast<std::size_t>(std::ceil(fraction * e->path.size()));
      out.push_back({e->instr_id, walk(*e, std::max<std::size_t>(1, n))});
    }
    return out;
  }
  std::vector<std::vector<agents::RouteCandidate>> propose_routes(
      const std::vector<const data::Episode*>& episodes, const agents::DecodeOptions&) override {
    std::vector<std::vector<agents::RouteCandidate>> out;
    for (const auto* e : episodes) {
      agents::RouteCandidate stay, whole;
      stay.score = 0.0;
      stay.route = {e->path.front()};
      stay.trajectory = walk(*e, 1);
      whole.score = -1.0;
      whole.route = e->path;
      whole.trajectory = walk(*e, e->path.size());
      for (auto* c : {&stay, &whole}) c->start_heading = e->heading, c->stopped = true;
      out.push_back({stay, whole});
    }
    return out;
  }
  agents::ReferenceLayout reference_layout() const override {
    agents::ReferenceLayout layout;
    layout.source = "envdrop";  // one torch.save checkpoint of parts, as EnvDrop saves
    layout.parts = {"walker"};
    layout.one_checkpoint = true;
    layout.names = {{"reach", "walker.reach"}};
    return layout;
  }
  torch::nn::Module& reference_module() override { return *net_; }
  json probe(const json&) override { return {{"logits", {net_->reach.item<double>()}}}; }

  agents::RouteProposer* route_proposer() override { return this; }
  agents::ReferenceWeights* reference_weights() override { return this; }
};

class ToyWriter : public ToyAgent<WriterNet>, public agents::RouteScorer {
 public:
  ToyWriter(const agents::Workspace& ws, torch::Device device) : ToyAgent(ws, device, "writer") {}
  std::string kind() const override { return "toy_writer"; }
  agents::Produces produces() const override { return agents::Produces::kInstructions; }

  agents::StepLosses train_step(const std::vector<const data::Episode*>&, bool) override {
    agents::StepLosses out;
    out.total = (net_->fluency - 1).pow(2).sum();
    out.terms = {{"fluency", out.total}};
    return out;
  }
  std::vector<eval::AgentResult> decode(const std::vector<const data::Episode*>&,
                                        const agents::DecodeOptions&) override {
    throw DataError("--decode", "", "--decode", "toy_writer writes instructions");
  }
  std::vector<std::vector<std::string>> describe(const std::vector<const data::Episode*>& episodes,
                                                 const agents::DecodeOptions& options) override {
    refuse_search(options, kind());
    return std::vector<std::vector<std::string>>(episodes.size(), kFixedInstruction);
  }
  std::vector<double> score_routes(const std::vector<const data::Episode*>& routes) override {
    std::vector<double> out;
    for (const auto* r : routes) out.push_back(r->path.size() > 1 ? 0.0 : -10.0);
    return out;
  }

  agents::RouteScorer* route_scorer() override { return this; }
};

template <class A>
agents::AgentKind toy_kind(const std::string& name, agents::Produces produces) {
  agents::AgentKind kind;
  kind.name = name;
  kind.description = "a test's toy agent (tests/tools/test_fourth_agent.cpp)";
  kind.make = [](const agents::Workspace& ws, torch::Device device) {
    return std::make_unique<A>(ws, device);
  };
  kind.produces = produces;
  return kind;
}

struct Outcome {
  int code;
  std::string out, err;
};

// One of the tools' command lines, in this process, with its stdout and stderr.
template <class Cli>
Outcome run_cli(Cli cli, const std::string& tool, std::vector<std::string> args) {
  args.insert(args.begin(), tool);
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  testing::internal::CaptureStdout();
  testing::internal::CaptureStderr();
  const int code = cli(static_cast<int>(argv.size()), argv.data());
  std::string out = testing::internal::GetCapturedStdout();
  return {code, out, testing::internal::GetCapturedStderr()};
}
Outcome vln_train(std::vector<std::string> args) {
  return run_cli(tools::run_vln_train, "vln_train", std::move(args));
}
Outcome vln_eval(std::vector<std::string> args) {
  return run_cli(
      [](int argc, char** argv) {
        return tools::run_vln_eval(argc, argv, tools::full_eval_extensions());
      },
      "vln_eval", std::move(args));
}
Outcome vln_import(std::vector<std::string> args) {
  return run_cli(tools::run_vln_import, "vln_import", std::move(args));
}

std::string temp_path(const std::string& name) {
  return (fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()))).string();
}

class FourthAgent : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    agents::register_agent(toy_kind<ToyWalker>("toy_walker", agents::Produces::kRoutes));
    agents::register_agent(toy_kind<ToyWriter>("toy_writer", agents::Produces::kInstructions));
    dir_ = temp_path("vln_fourth_agent");
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    for (const char* kind : {"toy_walker", "toy_writer"}) {
      const json recipe = {{"agent", {{"kind", kind}}},
                           {"data",
                            {{"dir", vln::test::tiny_world()},
                             {"features", "synthetic"},
                             {"val_splits", {"val_seen", "val_unseen"}}}},
                           {"tokenizer", {{"min_count", 1}}},
                           {"train",
                            {{"iters", 40},
                             {"val_interval", 10},
                             {"batch_size", 8},
                             {"optimizer", "adam"},
                             {"lr", 0.2},
                             {"weight_decay", 0.0},
                             {"threads", 1}}}};
      io::write_file_atomic(recipe_path(kind), recipe.dump(2));
    }
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }

  static std::string recipe_path(const std::string& kind) { return dir_ + "/" + kind + ".json"; }
  static std::string path(const std::string& name) { return dir_ + "/" + name; }
  // vln_eval --json's aggregate metrics of a decode.
  static json metrics(const Outcome& o) {
    EXPECT_EQ(o.code, 0) << o.err;
    return json::parse(o.out).at("summary");
  }

  static std::string dir_;
};
std::string FourthAgent::dir_;

TEST_F(FourthAgent, IsRegisteredListedAndNamedInErrors) {
  const auto& kinds = agents::agent_kinds();
  ASSERT_GE(kinds.size(), 7u);
  EXPECT_EQ(kinds[kinds.size() - 2].name, "toy_walker");
  EXPECT_NE(agents::agent_kinds_markdown().find("`toy_writer`"), std::string::npos);
  const auto schema = vln_train({"--schema"});
  EXPECT_EQ(schema.code, 0);
  EXPECT_NE(schema.out.find("`toy_walker`"), std::string::npos);
  EXPECT_NE(vln_train({"--help"}).out.find("toy_walker | toy_writer"), std::string::npos);
  // An unknown kind lists the registered ones, this test's included.
  const auto unknown = vln_train({"--recipe", recipe_path("toy_walker"), "--set",
                                  "agent.kind=toy_flyer", "--out", path("unknown")});
  EXPECT_EQ(unknown.code, 2);
  EXPECT_NE(unknown.err.find("agent.kind"), std::string::npos) << unknown.err;
  EXPECT_NE(unknown.err.find("toy_walker"), std::string::npos) << unknown.err;
  EXPECT_FALSE(fs::exists(path("unknown")));
  // What its entry accepts: no module attachment.
  const auto causal = vln_train({"--recipe", recipe_path("toy_walker"), "--set",
                                 "causal.enabled=true", "--out", path("causal")});
  EXPECT_EQ(causal.code, 2);
  EXPECT_NE(causal.err.find("causal.attach"), std::string::npos) << causal.err;
}

TEST_F(FourthAgent, TrainsResumesAndDecodesThroughTheTools) {
  const auto straight = path("walker"), resumed = path("walker_resumed");
  const std::vector<std::string> common = {"--recipe", recipe_path("toy_walker"), "--no-progress"};
  auto args = common;
  args.insert(args.end(), {"--out", straight});
  const auto trained = vln_train(args);
  ASSERT_EQ(trained.code, 0) << trained.err;
  EXPECT_NE(trained.out.find("trained 40 iterations"), std::string::npos) << trained.out;
  args = common;
  args.insert(args.end(), {"--out", resumed, "--stop-after", "20"});
  ASSERT_EQ(vln_train(args).code, 0);
  args = common;
  args.insert(args.end(), {"--out", resumed, "--resume"});
  const auto second = vln_train(args);
  ASSERT_EQ(second.code, 0) << second.err;
  // The resumed run logged what the straight one did, line for line.
  const auto lines = [](const std::string& run, const std::string& type) {
    std::vector<json> out;
    std::ifstream in(run + "/log.jsonl");
    for (std::string line; std::getline(in, line);) {
      auto entry = json::parse(line);
      if (entry.value("type", "") == type) out.push_back(entry);
    }
    return out;
  };
  const auto train_lines = lines(straight, "train");
  ASSERT_EQ(train_lines.size(), 40u);
  EXPECT_EQ(lines(resumed, "train"), train_lines);
  EXPECT_EQ(lines(resumed, "val"), lines(straight, "val"));
  EXPECT_LT(train_lines.back()["loss_reach"].get<double>(),
            train_lines.front()["loss_reach"].get<double>());

  // vln_eval --run: the selected checkpoint walks every path to its end (SR 1, NE 0); the
  // results file in the run holds the reference paths.
  const auto scored = metrics(vln_eval({"--run", straight, "--split", "val_unseen", "--json"}));
  EXPECT_DOUBLE_EQ(scored.at("success_rate").get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(scored.at("nav_error").get<double>(), 0.0);
  const auto results = eval::read_results(straight + "/results_val_unseen.json");
  const auto episodes = data::Dataset(vln::test::tiny_world()).load_episodes("val_unseen");
  ASSERT_EQ(results.size(), episodes.size());
  for (std::size_t i = 0; i < results.size(); ++i) {
    ASSERT_EQ(results[i].trajectory.size(), episodes[i].path.size()) << results[i].instr_id;
    EXPECT_EQ(results[i].trajectory.back().viewpoint, episodes[i].path.back());
  }
  // A search it does not have is refused with the option named.
  const auto beam = vln_eval({"--run", straight, "--split", "val_unseen", "--decode", "beam"});
  EXPECT_EQ(beam.code, 2);
  EXPECT_NE(beam.err.find("--decode"), std::string::npos) << beam.err;
}

TEST_F(FourthAgent, WritesScoresAndRescoresRoutesPragmatically) {
  const auto walker = path("walker_for_pragmatic"), writer = path("writer");
  ASSERT_EQ(
      vln_train({"--recipe", recipe_path("toy_walker"), "--no-progress", "--out", walker}).code, 0);
  const auto trained =
      vln_train({"--recipe", recipe_path("toy_writer"), "--no-progress", "--out", writer});
  ASSERT_EQ(trained.code, 0) << trained.err;
  EXPECT_NE(trained.out.find("selected val BLEU"), std::string::npos) << trained.out;

  // The writer's instructions for val_seen, written into its run and scored by BLEU as any
  // speaker's: the fixed instruction for every path, and the BLEU of exactly that.
  const auto described = vln_eval({"--run", writer, "--split", "val_seen", "--json"});
  ASSERT_EQ(described.code, 0) << described.err;
  const auto written = io::read_json(writer + "/instructions_val_seen.json");
  ASSERT_FALSE(written.empty());
  for (const auto& [id, entry] : written.items())
    EXPECT_EQ(entry.at("words").get<std::vector<std::string>>(), kFixedInstruction) << id;
  const auto split = data::Dataset(vln::test::tiny_world()).load_episodes("val_seen");
  const auto expected = eval::score_instructions(
      split, data::read_generated_instructions(writer + "/instructions_val_seen.json"), "written",
      "val_seen");
  EXPECT_NEAR(json::parse(described.out).at("bleu").get<double>(), 100 * expected.bleu.bleu, 1e-9);

  // Pragmatic inference: alone, the walker's search prefers staying (SR 0); rescored with the
  // writer, lambda chosen on val_seen, it takes the whole path (SR 1).
  const std::vector<std::string> pragmatic = {
      "--run", walker,     "--split", "val_unseen", "--decode", "pragmatic", "--speaker",
      writer,  "--search", "beam",    "--beam",     "2",        "--json"};
  auto listener_only = pragmatic;
  listener_only.insert(listener_only.end(), {"--lambda", "0"});
  EXPECT_DOUBLE_EQ(metrics(vln_eval(listener_only)).at("success_rate").get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(metrics(vln_eval(pragmatic)).at("success_rate").get<double>(), 1.0);
  const auto choice =
      io::read_json(walker + "/results_val_unseen_pragmatic_beam2.json.pragmatic.json");
  EXPECT_EQ(choice.at("lambda_split"), "val_seen");
  EXPECT_GT(choice.at("lambda").get<double>(), 0.0);
  // The walker scores no routes: as the speaker it is refused, naming its kind.
  auto no_scorer = pragmatic;
  no_scorer[7] = walker;
  const auto refused = vln_eval(no_scorer);
  EXPECT_EQ(refused.code, 2);
  EXPECT_NE(refused.err.find("agent.kind toy_walker does not"), std::string::npos) << refused.err;
}

TEST_F(FourthAgent, ImportsWeightsThroughVlnImport) {
  // A reference checkpoint in EnvDrop's layout, {"walker": {"state_dict": {...}, "epoch": 7}},
  // as torch.save writes it (legacy format).
  namespace bytes = vln::test::torch_save_bytes;
  const auto save = [&](const std::string& name, const std::string& state_dict,
                        const std::vector<std::string>& storages, const std::string& data) {
    const auto part = bytes::dict({{"state_dict", state_dict}, {"epoch", bytes::int1(7)}});
    std::ofstream(path(name), std::ios::binary)
        << bytes::legacy_file(bytes::dict({{"walker", part}}), storages, data);
    return path(name);
  };
  const auto reach = bytes::tensor("FloatStorage", "0", 1);
  const auto checkpoint =
      save("walker.pt", bytes::dict({{"reach", reach}}), {"0"}, bytes::floats({6.f}));
  const auto vocab = path("vocab.txt");
  io::write_file_atomic(vocab, "<PAD>\n<UNK>\n<EOS>\nwalk\nto\nthe\n");
  const auto imported = path("imported");
  const auto done = vln_import({"--from", "envdrop", checkpoint, "--vocab", vocab, "--recipe",
                                recipe_path("toy_walker"), "--out", imported});
  ASSERT_EQ(done.code, 0) << done.err;
  // Its probe reads the imported weight; vln_eval decodes the run at the reference's epoch.
  io::write_file_atomic(path("probe.json"), "{}");
  const auto probed = vln_import({"--probe-step", path("probe.json"), "--out", imported});
  ASSERT_EQ(probed.code, 0) << probed.err;
  EXPECT_DOUBLE_EQ(json::parse(probed.out).at("logits").at(0).get<double>(), 6.0);
  EXPECT_DOUBLE_EQ(metrics(vln_eval({"--run", imported, "--split", "val_unseen", "--json"}))
                       .at("success_rate")
                       .get<double>(),
                   1.0);
  EXPECT_EQ(io::read_json(imported + "/run.json").at("imported").at("from"), "envdrop");

  // A tensor the layout does not name is refused, naming it; nothing is written.
  const auto extra_file =
      save("extra.pt",
           bytes::dict({{"reach", reach}, {"stride", bytes::tensor("FloatStorage", "1", 2)}}),
           {"0", "1"}, bytes::floats({6.f}) + bytes::floats({0.f, 0.f}));
  const auto extra = vln_import({"--from", "envdrop", extra_file, "--vocab", vocab, "--recipe",
                                 recipe_path("toy_walker"), "--out", path("extra")});
  EXPECT_EQ(extra.code, 2);
  EXPECT_NE(extra.err.find("walker.state_dict.stride"), std::string::npos) << extra.err;
  EXPECT_FALSE(fs::exists(path("extra") + "/checkpoints"));
}

}  // namespace
