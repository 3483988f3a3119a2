#include "vln/study/study.hpp"

#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <regex>
#include <set>

#include "vln/core/error.hpp"
#include "vln/core/hash.hpp"
#include "vln/core/io.hpp"
#include "vln/core/revision.hpp"
#include "vln/data/dataset.hpp"

namespace fs = std::filesystem;

namespace vln::study {

using nlohmann::json;

namespace {

// Decoding costs next to training, in training iterations per output: a greedy split takes
// about what 3 % of a run's iterations take, a pragmatic one (a wide search and a speaker)
// ten times that. Only the progress bar's ETA reads these.
constexpr double kGreedyOutputShare = 0.03, kSearchOutputShare = 0.3;

std::string cell_file_name(const std::string& id) {
  std::string out = id;
  std::replace(out.begin(), out.end(), '/', '.');
  return out;
}

// Arms in an order where every arm comes after the arms its overrides name.
std::vector<const Arm*> arms_in_dependency_order(const Plan& plan) {
  std::vector<const Arm*> out;
  std::set<std::string> placed;
  std::function<void(const Arm&)> place = [&](const Arm& arm) {
    if (placed.count(arm.name)) return;
    for (const auto& ref : run_references(arm)) place(plan.arm(ref));
    placed.insert(arm.name);
    out.push_back(&arm);
  };
  for (const auto& arm : plan.arms) place(arm);
  return out;
}

// Every seed of the plan and its arms, in order of first appearance.
std::vector<std::int64_t> all_seeds(const Plan& plan) {
  std::vector<std::int64_t> out = plan.seeds;
  for (const auto& arm : plan.arms)
    for (auto s : arm.seeds)
      if (std::find(out.begin(), out.end(), s) == out.end()) out.push_back(s);
  return out;
}

bool arm_has_seed(const Plan& plan, const Arm& arm, std::int64_t seed) {
  const auto& seeds = plan.seeds_of(arm);
  return std::find(seeds.begin(), seeds.end(), seed) != seeds.end();
}

void add_file_hash(std::vector<std::string>& lines, const fs::path& file, const fs::path& root) {
  lines.push_back(fs::relative(file, root).string() + " " +
                  hash::to_hex(hash::file_hash(file.string())));
}

void add_matching(std::vector<std::string>& lines, const fs::path& dir, const std::regex& name,
                  const fs::path& root) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return;
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(dir))
    if (entry.is_regular_file() && std::regex_match(entry.path().filename().string(), name))
      files.push_back(entry.path());
  std::sort(files.begin(), files.end());
  for (const auto& f : files) add_file_hash(lines, f, root);
}

// Where `recorded` first differs from `expected` on expected's keys ("" if nowhere); a
// record may hold more (the command it ran).
std::string first_difference(const json& expected, const json& recorded) {
  for (const auto& [key, value] : expected.items()) {
    if (!recorded.contains(key)) return "/" + key;
    const auto patch = json::diff(recorded[key], value);
    if (!patch.empty()) return "/" + key + patch[0].value("path", std::string());
  }
  return "";
}

}  // namespace

Study::Study(Plan plan, std::string dir) : plan_(std::move(plan)), dir_(std::move(dir)) {
  plan_path_ = dir_ + "/plan.json";
  add_cells();
}

void Study::add_cells() {
  std::map<std::pair<std::string, std::int64_t>, std::size_t> train_index;
  const auto order = arms_in_dependency_order(plan_);
  for (auto seed : all_seeds(plan_))
    for (const Arm* arm : order) {
      if (!arm_has_seed(plan_, *arm, seed)) continue;
      Cell c;
      c.id = "train/" + arm->name + "/s" + std::to_string(seed);
      c.arm = arm->name;
      c.seed = seed;
      c.weight = std::max<std::int64_t>(1, recipe(*arm, seed).iters);
      for (const auto& ref : run_references(*arm)) {
        const auto dep = train_index.at({ref, seed});
        c.depends_on.push_back(dep);
        c.stage = std::max(c.stage, cells_[dep].stage + 1);
      }
      train_index[{arm->name, seed}] = cells_.size();
      cells_.push_back(std::move(c));
    }
  const std::size_t trains = cells_.size();
  for (std::size_t t = 0; t < trains; ++t)
    for (std::size_t d = 0; d < plan_.decodings.size(); ++d) {
      const auto& decoding = plan_.decodings[d];
      const Cell& run = cells_[t];
      if (!plan_.decodes(decoding, run.arm)) continue;
      Cell c;
      c.id = "decode/" + run.arm + "/s" + std::to_string(run.seed) + "/" + decoding.name;
      c.kind = CellKind::kDecode;
      c.arm = run.arm;
      c.seed = run.seed;
      c.decoding = d;
      c.depends_on.push_back(t);
      if (auto s = decoding.speakers.find(run.arm); s != decoding.speakers.end())
        c.depends_on.push_back(train_index.at({s->second, run.seed}));
      for (auto dep : c.depends_on) c.stage = std::max(c.stage, cells_[dep].stage + 1);
      const double share = decoding.decode == "greedy" ? kGreedyOutputShare : kSearchOutputShare;
      c.weight = std::max<std::int64_t>(
          1, static_cast<std::int64_t>(share * static_cast<double>(run.weight) *
                                       static_cast<double>(decode_outputs(c).size())));
      cells_.push_back(std::move(c));
    }
}

const Cell& Study::cell(const std::string& id) const {
  for (const auto& c : cells_)
    if (c.id == id) return c;
  throw DataError(plan_.source, "", "--cell",
                  "the plan has no cell \"" + id + "\" (vln_study commands lists them)");
}

std::string Study::run_dir(const std::string& arm, std::int64_t seed) const {
  return dir_ + "/runs/" + arm + "/s" + std::to_string(seed);
}

std::string Study::log_path(const Cell& cell) const {
  return dir_ + "/logs/" + cell_file_name(cell.id) + ".log";
}

std::vector<std::string> Study::overrides(const Arm& arm, std::int64_t seed) const {
  static const std::regex reference(R"(\{run:([^}]*)\})");
  std::vector<std::string> out;
  for (const auto& [key, value] : arm.set) {
    json v = value;
    if (v.is_string()) {
      const auto text = v.get<std::string>();
      std::string resolved;
      auto last = text.cbegin();
      for (std::sregex_iterator it(text.begin(), text.end(), reference), end; it != end; ++it) {
        resolved.append(last, (*it)[0].first);
        resolved += run_dir((*it)[1].str(), seed);
        last = (*it)[0].second;
      }
      resolved.append(last, text.cend());
      v = resolved;
    }
    out.push_back(key + "=" + v.dump());
  }
  out.push_back("data.dir=" + json(plan_.world).dump());
  out.push_back("train.seed=" + std::to_string(seed));
  out.push_back("train.threads=" + std::to_string(plan_.threads));
  return out;
}

recipe::Recipe Study::recipe(const Arm& arm, std::int64_t seed) const {
  try {
    return recipe::load_recipe(arm.recipe, overrides(arm, seed));
  } catch (const DataError& e) {
    throw DataError(plan_.source, "arm " + arm.name, "recipe", e.what());
  }
}

std::vector<DecodeOutput> Study::decode_outputs(const Cell& cell) const {
  std::vector<DecodeOutput> out;
  if (cell.kind != CellKind::kDecode) return out;
  const auto& decoding = plan_.decodings[cell.decoding];
  const auto dir = run_dir(cell.arm, cell.seed) + "/study/";
  for (const auto& checkpoint : plan_.checkpoints)
    for (const auto& split : plan_.report_splits) {
      // Pragmatic inference chooses lambda on its split: that split is not reported.
      if (decoding.decode == "pragmatic" && split == decoding.lambda_split) continue;
      out.push_back(
          {checkpoint, split, dir + decoding.name + "_" + checkpoint + "_" + split + ".json"});
    }
  return out;
}

std::vector<std::string> Study::cell_command(const Cell& cell, const Environment& env) const {
  return {env.bin_dir + "/vln_study", "cell", plan_path_, "--study", dir_, "--cell", cell.id};
}

std::vector<std::string> Study::train_command(const Cell& cell, const Environment& env,
                                              bool resume) const {
  const Arm& arm = plan_.arm(cell.arm);
  std::vector<std::string> out = {env.bin_dir + "/vln_train",   "--recipe",     arm.recipe, "--out",
                                  run_dir(cell.arm, cell.seed), "--no-progress"};
  for (const auto& o : overrides(arm, cell.seed)) {
    out.push_back("--set");
    out.push_back(o);
  }
  if (resume) out.push_back("--resume");
  return out;
}

std::vector<std::string> Study::eval_command(const Cell& cell, const DecodeOutput& output,
                                             const Environment& env) const {
  const auto& d = plan_.decodings[cell.decoding];
  std::vector<std::string> out = {env.bin_dir + "/vln_eval",
                                  "--run",
                                  run_dir(cell.arm, cell.seed),
                                  "--split",
                                  output.split,
                                  "--json",
                                  "--log-level",
                                  "warn"};
  if (output.checkpoint != "best") out.insert(out.end(), {"--checkpoint", output.checkpoint});
  if (d.decode != "greedy") out.insert(out.end(), {"--decode", d.decode});
  if (d.beam > 0) out.insert(out.end(), {"--beam", std::to_string(d.beam)});
  if (d.decode == "pragmatic")
    out.insert(out.end(), {"--speaker", run_dir(d.speakers.at(cell.arm), cell.seed), "--search",
                           d.search, "--lambda-split", d.lambda_split});
  return out;
}

std::string Study::record_path(const Cell& cell) const {
  const auto run = run_dir(cell.arm, cell.seed);
  if (cell.kind == CellKind::kTrain) return run + "/study_cell.json";
  return run + "/study/" + plan_.decodings[cell.decoding].name + ".cell.json";
}

nlohmann::json Study::expected_record(const Cell& cell, const Environment& env) const {
  json record = {{"cell", cell.id}, {"commit", env.commit}, {"world", env.world_fingerprint}};
  if (cell.kind == CellKind::kTrain) {
    record["recipe"] = recipe(plan_.arm(cell.arm), cell.seed).resolved;
    return record;
  }
  // A decode belongs to the checkpoints it decoded (and its speaker's).
  std::vector<std::pair<std::string, std::int64_t>> runs = {{cell.arm, cell.seed}};
  const auto& d = plan_.decodings[cell.decoding];
  if (auto s = d.speakers.find(cell.arm); s != d.speakers.end())
    runs.push_back({s->second, cell.seed});
  json hashes = json::object();
  for (const auto& [arm, seed] : runs)
    for (const char* name : {"best_val_unseen.pt", "last.pt"}) {
      const auto path = run_dir(arm, seed) + "/checkpoints/" + name;
      hashes[arm + "/" + name] = io::exists(path) ? hash::to_hex(hash::file_hash(path)) : "";
    }
  record["checkpoints"] = hashes;
  record["outputs"] = json::array();
  for (const auto& o : decode_outputs(cell)) record["outputs"].push_back(o.path);
  return record;
}

CellStatus Study::status(const Cell& cell, const Environment& env) const {
  const auto record = record_path(cell);
  const auto run = run_dir(cell.arm, cell.seed);
  if (cell.kind == CellKind::kTrain && !io::exists(record))
    return io::exists(run) ? CellStatus{CellStatus::kRedo,
                                        "its run directory was not started by "
                                        "this study (no study_cell.json)"}
                           : CellStatus{CellStatus::kNew, "not started"};
  if (!io::exists(record)) return {CellStatus::kNew, "not decoded"};
  json recorded;
  try {
    recorded = io::read_json(record);
  } catch (const DataError& e) {
    return {CellStatus::kRedo, std::string("its record is unreadable: ") + e.what()};
  }
  const json expected = expected_record(cell, env);
  if (!recorded.is_object()) return {CellStatus::kRedo, record + " is not a cell record"};
  for (const char* key : {"commit", "world"})
    if (recorded.value(key, json()) != expected[key])
      return {CellStatus::kRedo, std::string("recorded ") + key + " " +
                                     recorded.value(key, json()).dump() + ", now " +
                                     expected[key].dump()};
  if (const auto at = first_difference(expected, recorded); !at.empty())
    return {CellStatus::kRedo,
            "its recorded " + std::string(cell.kind == CellKind::kTrain ? "recipe" : "inputs") +
                " differ at " + at};
  if (cell.kind == CellKind::kDecode) {
    for (const auto& o : decode_outputs(cell))
      if (!io::exists(o.path)) return {CellStatus::kNew, o.path + " missing"};
    return {CellStatus::kDone, "its checkpoints, commit and world match"};
  }
  const auto iters = recipe(plan_.arm(cell.arm), cell.seed).iters;
  if (training_finished(run, iters)) {
    const auto run_json = run + "/run.json";
    const auto trained_at =
        io::exists(run_json) ? io::read_json(run_json).value("git_revision", "") : "";
    if (trained_at != env.commit)
      return {CellStatus::kRedo, "run.json says it was trained at commit " + trained_at};
    return {CellStatus::kDone, "world, commit and recipe match"};
  }
  if (io::exists(run + "/checkpoints/last.pt"))
    return {CellStatus::kResume, "interrupted; continues from checkpoints/last.pt"};
  return {CellStatus::kNew, "nothing checkpointed yet"};
}

Environment current_environment(const Plan& plan) {
  Environment env;
  std::error_code ec;
  const auto self = fs::read_symlink("/proc/self/exe", ec);
  if (ec) throw DataError("/proc/self/exe", "", "", "cannot find this executable: " + ec.message());
  env.bin_dir = self.parent_path().string();
  env.commit = source_revision();
  env.world_fingerprint = world_fingerprint(plan.world);
  return env;
}

std::string world_fingerprint(const std::string& dir) {
  const data::Dataset dataset(dir);
  const fs::path root(dir);
  std::vector<std::string> lines;
  for (const char* name : {"scans.txt", "world.json"})
    if (io::exists(dir + "/" + name)) add_file_hash(lines, root / name, root);
  add_matching(lines, root, std::regex("R2R_.*\\.json"), root);
  add_matching(lines, root / "r2r", std::regex("R2R_.*\\.json"), root);
  // The connectivity directory may sit beside the dataset (the real R2R layout).
  std::vector<std::string> graphs;
  add_matching(graphs, dataset.connectivity_dir(), std::regex(".*\\.(json|txt)"),
               dataset.connectivity_dir());
  for (auto& g : graphs) lines.push_back("connectivity/" + g);
  for (const auto& f : dataset.feature_files()) add_file_hash(lines, f, root);
  std::string text;
  for (const auto& l : lines) text += l + "\n";
  if (lines.empty()) throw DataError(dir, "", "world", "holds no dataset files to fingerprint");
  return hash::to_hex(hash::content_hash(text));
}

bool training_finished(const std::string& run_dir, std::int64_t iters) {
  std::ifstream in(run_dir + "/log.jsonl");
  for (std::string line; std::getline(in, line);) {
    if (line.find("\"selection\"") == std::string::npos) continue;
    const auto record = json::parse(line, nullptr, false);
    if (!record.is_discarded() && record.value("type", "") == "selection" &&
        record.value("iter", std::int64_t{-1}) == iters)
      return true;
  }
  return false;
}

}  // namespace vln::study
