#include "vln/study/runner.hpp"

#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <set>
#include <thread>

#include "process.hpp"
#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/core/progress.hpp"

namespace fs = std::filesystem;

namespace vln::study {

using nlohmann::json;

namespace {

// A run directory that no longer matches the plan goes to <study>/stale/<arm>/s<seed>.<n>.
void move_aside(const Study& study, const Cell& cell) {
  const auto run = study.run_dir(cell.arm, cell.seed);
  const auto base = study.dir() + "/stale/" + cell.arm + "/s" + std::to_string(cell.seed);
  fs::create_directories(fs::path(base).parent_path());
  std::string target;
  for (int n = 1;; ++n)
    if (!fs::exists(target = base + "." + std::to_string(n))) break;
  fs::rename(run, target);
  VLN_WARN(cell.id << ": moved the old run to " << target);
}

void write_record(const Study& study, const Cell& cell, json record) {
  const auto path = study.record_path(cell);
  fs::create_directories(fs::path(path).parent_path());
  io::write_file_atomic(path, record.dump(2) + "\n");
}

int train_cell(const Study& study, const Cell& cell, const Environment& env,
               const CellStatus& status) {
  if (status.state == CellStatus::kRedo) move_aside(study, cell);
  const bool resume = status.state == CellStatus::kResume;
  const auto command = study.train_command(cell, env, resume);
  json record = study.expected_record(cell, env);
  record["command"] = shell_line(command);
  write_record(study, cell, record);
  VLN_INFO(cell.id << ": " << shell_line(command));
  const int code = wait_process(start_process(command, ""));
  if (code != 0) return code;
  const auto run = study.run_dir(cell.arm, cell.seed);
  const auto trained_at = io::read_json(run + "/run.json").value("git_revision", "");
  if (trained_at != env.commit)
    throw DataError(run + "/run.json", "", "git_revision",
                    "vln_train recorded commit " + trained_at + ", vln_study runs at " +
                        env.commit + ": build both from one checkout");
  return 0;
}

int decode_cell(const Study& study, const Cell& cell, const Environment& env) {
  json record = study.expected_record(cell, env);
  // Outputs already written against the same checkpoints are kept (a pragmatic decode is long).
  std::set<std::string> done;
  if (io::exists(study.record_path(cell))) {
    const json old = io::read_json(study.record_path(cell));
    bool same = true;
    for (const auto& [key, value] : record.items()) same = same && old.value(key, json()) == value;
    if (same)
      for (const auto& path : old.value("done", json::array()))
        if (io::exists(path.get<std::string>())) done.insert(path.get<std::string>());
  }
  record["done"] = json::array();
  for (const auto& path : done) record["done"].push_back(path);
  write_record(study, cell, record);
  for (const auto& output : study.decode_outputs(cell)) {
    if (done.count(output.path)) continue;
    const auto command = study.eval_command(cell, output, env);
    VLN_INFO(cell.id << ": " << shell_line(command) << " > " << output.path);
    const auto partial = output.path + ".partial";
    const int code = wait_process(start_process(command, partial, ""));
    if (code != 0) {
      std::error_code ignored;
      fs::remove(partial, ignored);
      return code;
    }
    fs::rename(partial, output.path);
    record["done"].push_back(output.path);
    write_record(study, cell, record);
  }
  return 0;
}

// How far a training cell is, read from its log.jsonl as it grows.
class TrainProgress {
 public:
  explicit TrainProgress(std::string log) : log_(std::move(log)) {}
  std::int64_t iterations() {
    std::ifstream in(log_);
    if (!in) return count_;
    in.seekg(static_cast<std::streamoff>(offset_));
    std::string line;
    while (std::getline(in, line)) {
      if (in.eof()) break;  // a line still being written
      offset_ += line.size() + 1;
      if (line.find("\"type\":\"train\"") != std::string::npos) ++count_;
    }
    return count_;
  }

 private:
  std::string log_;
  std::size_t offset_ = 0;
  std::int64_t count_ = 0;
};

const char* state_word(CellStatus::State state) {
  switch (state) {
    case CellStatus::kDone: return "reused";
    case CellStatus::kResume: return "resumes";
    case CellStatus::kRedo: return "redone";
    case CellStatus::kNew: return "new";
  }
  return "";
}

// The cells' states before running, said once; a cell whose inputs are to be (re)made is
// pending whatever its record says.
std::vector<CellStatus> initial_states(const Study& study, const Environment& env) {
  std::vector<CellStatus> states;
  std::map<CellStatus::State, int> counts;
  for (const auto& cell : study.cells()) {
    CellStatus s = study.status(cell, env);
    for (auto dep : cell.depends_on)
      if (states[dep].state != CellStatus::kDone && s.state == CellStatus::kDone)
        s = {CellStatus::kNew, "its inputs are not done yet"};
    ++counts[s.state];
    if (s.state != CellStatus::kNew || cell.kind == CellKind::kTrain)
      VLN_INFO(cell.id << ": " << state_word(s.state) << " (" << s.why << ")");
    states.push_back(s);
  }
  VLN_INFO(study.cells().size() << " cells: " << counts[CellStatus::kDone] << " reused, "
                                << counts[CellStatus::kResume] << " to resume, "
                                << counts[CellStatus::kRedo] << " to redo, "
                                << counts[CellStatus::kNew] << " new");
  return states;
}

struct Running {
  std::size_t cell;
  std::chrono::steady_clock::time_point started;
  std::unique_ptr<TrainProgress> progress;
};

class Scheduler {
 public:
  Scheduler(const Study& study, const Environment& env, const RunOptions& options)
      : study_(study), env_(env), options_(options), cells_(study.cells()) {
    states_ = initial_states(study, env);
    for (std::size_t i = 0; i < cells_.size(); ++i) {
      total_ += cells_[i].weight;
      if (states_[i].state == CellStatus::kDone) finished_[i] = 0, done_weight_ += cells_[i].weight;
    }
  }

  int run() {
    fs::create_directories(study_.dir() + "/logs");
    ProgressBar bar("study " + study_.plan().name, total_, "it", options_.progress);
    bar.start_at(done_weight_ + resumed_iterations());
    while (true) {
      launch_ready();
      if (running_.empty()) break;
      if (auto ended = ended_child()) {
        finish(ended->first, ended->second);
      } else {
        std::this_thread::sleep_for(std::chrono::milliseconds(500));
      }
      bar.set(progress(), status_line());
    }
    bar.finish();
    return report();
  }

 private:
  bool ready(std::size_t i) const {
    if (finished_.count(i) || blocked_.count(i)) return false;
    for (const auto& [pid, r] : running_)
      if (r.cell == i) return false;
    for (auto dep : cells_[i].depends_on)
      if (!finished_.count(dep) || finished_.at(dep) != 0) return false;
    return true;
  }

  void launch_ready() {
    // Decodes first: they are short and make partial results readable early.
    for (int pass = 0; pass < 2; ++pass)
      for (std::size_t i = 0; i < cells_.size(); ++i) {
        if (static_cast<int>(running_.size()) >= options_.jobs) return;
        const bool decode = cells_[i].kind == CellKind::kDecode;
        if (decode != (pass == 0) || !ready(i)) continue;
        launch(i);
      }
  }

  void launch(std::size_t i) {
    const Cell& cell = cells_[i];
    const auto log = study_.log_path(cell);
    const pid_t pid = start_process(study_.cell_command(cell, env_), log);
    Running r{i, std::chrono::steady_clock::now(), nullptr};
    if (cell.kind == CellKind::kTrain)
      r.progress =
          std::make_unique<TrainProgress>(study_.run_dir(cell.arm, cell.seed) + "/log.jsonl");
    running_.emplace(pid, std::move(r));
    VLN_INFO("started " << cell.id << " (log " << log << ")");
  }

  void finish(pid_t pid, int code) {
    auto it = running_.find(pid);
    if (it == running_.end()) return;
    const std::size_t i = it->second.cell;
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - it->second.started)
            .count();
    running_.erase(it);
    finished_[i] = code;
    if (code == 0) {
      done_weight_ += cells_[i].weight;
      VLN_INFO("done " << cells_[i].id << " in " << ProgressBar::format_duration(seconds));
    } else {
      VLN_ERROR(cells_[i].id << " failed (exit " << code << "); see "
                             << study_.log_path(cells_[i]));
      block_dependents(i);
    }
  }

  void block_dependents(std::size_t failed) {
    for (std::size_t i = 0; i < cells_.size(); ++i)
      for (auto dep : cells_[i].depends_on)
        if (dep == failed || blocked_.count(dep)) blocked_.insert(i);
  }

  std::int64_t resumed_iterations() {
    std::int64_t n = 0;
    for (std::size_t i = 0; i < cells_.size(); ++i)
      if (states_[i].state == CellStatus::kResume)
        n += TrainProgress(study_.run_dir(cells_[i].arm, cells_[i].seed) + "/log.jsonl")
                 .iterations();
    return n;
  }

  std::int64_t progress() {
    std::int64_t n = done_weight_;
    for (auto& [pid, r] : running_)
      if (r.progress) n += std::min(cells_[r.cell].weight, r.progress->iterations());
    return n;
  }

  std::string status_line() const {
    std::size_t done = 0;
    for (const auto& [i, code] : finished_) done += code == 0;
    return std::to_string(done) + "/" + std::to_string(cells_.size()) + " cells, " +
           std::to_string(running_.size()) + " running";
  }

  int report() const {
    int failed = 0;
    for (const auto& [i, code] : finished_)
      if (code != 0) ++failed;
    if (failed == 0 && blocked_.empty()) {
      VLN_INFO("every cell of " << study_.dir() << " is done; vln_study report " << study_.dir());
      return 0;
    }
    for (auto i : blocked_) VLN_ERROR(cells_[i].id << " skipped: a cell it needs failed");
    VLN_ERROR(failed << " cells failed, " << blocked_.size() << " skipped");
    return 1;
  }

  const Study& study_;
  const Environment& env_;
  const RunOptions& options_;
  const std::vector<Cell>& cells_;
  std::vector<CellStatus> states_;
  std::map<std::size_t, int> finished_;  // cell -> exit code
  std::set<std::size_t> blocked_;
  std::map<pid_t, Running> running_;
  std::int64_t total_ = 0, done_weight_ = 0;
};

std::string utc_now() {
  const std::time_t now = std::time(nullptr);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
  return buf;
}

}  // namespace

int run_cell(const Study& study, const Cell& cell, const Environment& env) {
  for (auto dep : cell.depends_on) {
    const auto& needed = study.cells()[dep];
    if (study.status(needed, env).state != CellStatus::kDone)
      throw DataError(study.plan().source, "", "--cell",
                      cell.id + " needs " + needed.id + " done first");
  }
  const CellStatus status = study.status(cell, env);
  if (status.state == CellStatus::kDone) {
    VLN_INFO(cell.id << ": reused (" << status.why << ")");
    return 0;
  }
  VLN_INFO(cell.id << ": " << state_word(status.state) << " (" << status.why << ")");
  if (cell.kind == CellKind::kTrain) return train_cell(study, cell, env, status);
  return decode_cell(study, cell, env);
}

int run_study(const Study& study, const Environment& env, const RunOptions& options) {
  // One thread per BLAS call: the runs share the cores (docs/DESIGN.md, threading).
  ::setenv("OPENBLAS_NUM_THREADS", "1", 0);
  Scheduler scheduler(study, env, options);
  return scheduler.run();
}

void prepare_study(const Plan& plan, const std::string& study_dir, bool replan) {
  const auto copy = study_dir + "/plan.json";
  fs::create_directories(study_dir);
  if (io::exists(copy)) {
    const auto old = io::read_file(copy);
    if (old == plan.text) return;
    if (!replan)
      throw DataError(plan.source, "", "plan",
                      "differs from the plan " + copy +
                          " this study was run with; a changed plan is a new study (another "
                          "--study) or, said openly, --replan (recorded in plan_history.jsonl)");
    std::ofstream history(study_dir + "/plan_history.jsonl", std::ios::app);
    history << json({{"date", utc_now()}, {"from", plan.source}, {"old", old}, {"new", plan.text}})
                   .dump()
            << "\n";
  }
  io::write_file_atomic(copy, plan.text);
}

}  // namespace vln::study
