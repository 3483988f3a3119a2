#include "vln/eval/results.hpp"

#include <algorithm>
#include <filesystem>
#include <iterator>
#include <nlohmann/json.hpp>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/json.hpp"
#include "vln/data/pyjson.hpp"

namespace vln::eval {

namespace {

// The validating reader: builds a DOM and checks it. It is the specification of every error
// message; parse_results() only runs it when the fast reader below declines a file.
std::vector<AgentResult> parse_results_checked(std::string_view text, const std::string& source) {
  nlohmann::json doc = io::parse_json(text, source);
  if (!doc.is_array())
    throw DataError(source, "", "",
                    std::string("expected a list of {\"instr_id\", \"trajectory\"} entries, got ") +
                        json::type_name(doc));
  std::vector<AgentResult> out;
  out.reserve(doc.size());
  for (std::size_t n = 0; n < doc.size(); ++n) {
    const auto& entry = doc[n];
    std::string record = "entry " + std::to_string(n);
    if (!entry.is_object())
      throw DataError(source, record, "",
                      std::string("expected an object, got ") + json::type_name(entry));
    AgentResult r;
    r.instr_id =
        json::get<std::string>(entry, "instr_id", {source, record}, "a string \"<path_id>_<k>\"");
    record += " (instr_id " + r.instr_id + ")";
    auto traj = json::get<nlohmann::json>(entry, "trajectory", {source, record},
                                          "a list of [viewpoint, heading, elevation]");
    if (!traj.is_array())
      throw DataError(source, record, "trajectory",
                      std::string("expected a list of [viewpoint, heading, elevation], got ") +
                          json::type_name(traj));
    if (traj.empty())
      throw DataError(source, record, "trajectory", "empty (must start with the start viewpoint)");
    r.trajectory.reserve(traj.size());
    for (std::size_t k = 0; k < traj.size(); ++k) {
      const auto& point = traj[k];
      std::string field = "trajectory[" + std::to_string(k) + "]";
      if (!point.is_array() || point.size() != 3)
        throw DataError(source, record, field,
                        std::string("expected [viewpoint, heading, elevation], got ") +
                            (point.is_array() ? "a list of " + std::to_string(point.size())
                                              : std::string(json::type_name(point))));
      if (!point[0].is_string())
        throw DataError(
            source, record, field + "[0]",
            std::string("expected a viewpoint id string, got ") + json::type_name(point[0]));
      for (int c = 1; c < 3; ++c)
        if (!point[static_cast<std::size_t>(c)].is_number())
          throw DataError(source, record, field + "[" + std::to_string(c) + "]",
                          std::string("expected a number (radians), got ") +
                              json::type_name(point[static_cast<std::size_t>(c)]));
      r.trajectory.push_back(
          {point[0].get<std::string>(), point[1].get<double>(), point[2].get<double>()});
    }
    out.push_back(std::move(r));
  }
  return out;
}

// Fast reader: nlohmann SAX events straight into AgentResults, no DOM. It accepts only files the
// checked reader accepts, and gives the same values (numbers as get<double>() converts them);
// on anything else - malformed JSON, a wrong type, a missing or repeated key, an empty
// trajectory - it stops (a handler returns false) and the caller falls back to the checked
// reader for the exact error. Keys other than instr_id and trajectory are skipped, as there.
// Strings are copied out of the lexer's token buffer rather than moved: the buffer then keeps its
// capacity for the next token, which costs fewer allocations than regrowing it every time.
class ResultsSax {
 public:
  explicit ResultsSax(std::vector<AgentResult>& out) : out_(out) {}

  bool complete() const { return state_ == State::kDone; }

  bool null() { return skip_scalar(); }
  bool boolean(bool /*value*/) { return skip_scalar(); }
  bool number_integer(std::int64_t value) { return number(static_cast<double>(value)); }
  bool number_unsigned(std::uint64_t value) { return number(static_cast<double>(value)); }
  bool number_float(double value, const std::string& /*text*/) { return number(value); }
  bool binary(nlohmann::json::binary_t& /*value*/) { return false; }
  bool parse_error(std::size_t /*byte*/, const std::string& /*token*/,
                   const nlohmann::json::exception& /*error*/) {
    return false;
  }

  bool string(std::string& value) {
    if (skip_.active()) return skip_scalar();
    switch (state_) {
      case State::kInstrId:
        out_.back().instr_id = value;
        state_ = State::kEntry;
        return true;
      case State::kPoint:
        if (coordinate_ != 0) return false;
        points_.back().viewpoint = value;
        ++coordinate_;
        return true;
      default: return false;
    }
  }

  bool start_object(std::size_t /*elements*/) {
    if (skip_.active()) return skip_open();
    switch (state_) {
      case State::kList:
        out_.emplace_back();
        has_instr_id_ = has_trajectory_ = false;
        state_ = State::kEntry;
        return true;
      default: return false;
    }
  }

  bool key(std::string& name) {
    if (skip_.active()) return true;
    if (state_ != State::kEntry) return false;
    if (name == "instr_id") {
      if (has_instr_id_) return false;  // repeated key: the DOM keeps the last; let it decide
      has_instr_id_ = true;
      state_ = State::kInstrId;
    } else if (name == "trajectory") {
      if (has_trajectory_) return false;
      has_trajectory_ = true;
      state_ = State::kTrajectoryValue;
    } else {
      skip_.begin();
    }
    return true;
  }

  bool end_object() {
    if (skip_.active()) return skip_close();
    if (state_ != State::kEntry || !has_instr_id_ || !has_trajectory_) return false;
    state_ = State::kList;
    return true;
  }

  bool start_array(std::size_t /*elements*/) {
    if (skip_.active()) return skip_open();
    switch (state_) {
      case State::kStart: state_ = State::kList; return true;
      case State::kTrajectoryValue:
        points_.clear();
        state_ = State::kTrajectory;
        return true;
      case State::kTrajectory:
        points_.emplace_back();
        coordinate_ = 0;
        state_ = State::kPoint;
        return true;
      default: return false;
    }
  }

  bool end_array() {
    if (skip_.active()) return skip_close();
    switch (state_) {
      case State::kList: state_ = State::kDone; return true;
      case State::kTrajectory:
        if (points_.empty()) return false;
        out_.back().trajectory.assign(std::make_move_iterator(points_.begin()),
                                      std::make_move_iterator(points_.end()));
        state_ = State::kEntry;
        return true;
      case State::kPoint:
        if (coordinate_ != 3) return false;
        state_ = State::kTrajectory;
        return true;
      default: return false;
    }
  }

 private:
  enum class State {
    kStart,            // before the top-level list
    kList,             // in the list, between entries
    kEntry,            // in an entry object, between keys
    kInstrId,          // the value of "instr_id" comes next
    kTrajectoryValue,  // the value of "trajectory" comes next
    kTrajectory,       // in the trajectory list, between points
    kPoint,            // in a [viewpoint, heading, elevation] point
    kDone,             // the top-level list has ended
  };

  bool number(double value) {
    if (skip_.active()) return skip_scalar();
    if (state_ != State::kPoint) return false;
    TrajectoryPoint& point = points_.back();
    if (coordinate_ == 1) {
      point.heading = value;
    } else if (coordinate_ == 2) {
      point.elevation = value;
    } else {
      return false;
    }
    ++coordinate_;
    return true;
  }
  // Events inside an ignored key's value; any other unexpected event declines the file.
  bool skip_scalar() {
    if (!skip_.active()) return false;
    skip_.scalar();
    return true;
  }
  bool skip_open() {
    skip_.open();
    return true;
  }
  bool skip_close() {
    skip_.close();
    return true;
  }

  std::vector<AgentResult>& out_;
  State state_ = State::kStart;
  int coordinate_ = 0;  // index of the next value in the current point
  json::SkippedValue skip_;
  bool has_instr_id_ = false, has_trajectory_ = false;
  // The trajectory being read; kept across entries so that each result's trajectory is
  // allocated once, at its final size.
  std::vector<TrajectoryPoint> points_;
};

}  // namespace

std::vector<AgentResult> parse_results(std::string_view text, const std::string& source) {
  std::vector<AgentResult> out;
  ResultsSax sax(out);
  if (nlohmann::json::sax_parse(text.begin(), text.end(), &sax) && sax.complete()) return out;
  return parse_results_checked(text, source);
}

std::vector<AgentResult> read_results(const std::string& path) {
  const io::FileBytes bytes(path);
  return parse_results(bytes.view(), path);
}

std::string write_results(const std::vector<AgentResult>& results) {
  std::string out = "[";
  for (std::size_t n = 0; n < results.size(); ++n) {
    if (n > 0) out += ", ";
    out += "{\"instr_id\": ";
    data::pyjson::append_string(out, results[n].instr_id);
    out += ", \"trajectory\": [";
    const auto& traj = results[n].trajectory;
    for (std::size_t k = 0; k < traj.size(); ++k) {
      if (k > 0) out += ", ";
      out += '[';
      data::pyjson::append_string(out, traj[k].viewpoint);
      out += ", " + data::pyjson::format_float(traj[k].heading) + ", " +
             data::pyjson::format_float(traj[k].elevation) + "]";
    }
    out += "]}";
  }
  out += "]";
  return out;
}

namespace {
namespace fs = std::filesystem;

// Whether `path` lies inside `dir` (both made absolute, "." and ".." and symlinks resolved).
bool is_inside(const fs::path& path, const fs::path& dir) {
  const auto p = fs::weakly_canonical(path), d = fs::weakly_canonical(dir);
  auto [d_end, p_at] = std::mismatch(d.begin(), d.end(), p.begin(), p.end());
  return d_end == d.end() && p_at != p.end();
}

bool same_file(const fs::path& a, const fs::path& b) {
  return fs::weakly_canonical(a) == fs::weakly_canonical(b);
}
}  // namespace

std::optional<std::string> run_results_path(const std::string& run_dir, const std::string& split,
                                            const std::string& checkpoint,
                                            const std::string& ablate,
                                            const std::string& decoding) {
  const fs::path run(run_dir), checkpoints = run / "checkpoints";
  std::string tag;
  if (checkpoint.empty() || checkpoint == "best" ||
      same_file(checkpoint, checkpoints / "best_val_unseen.pt"))
    tag = "";
  else if (checkpoint == "last" || same_file(checkpoint, checkpoints / "last.pt"))
    tag = "_last";
  else if (is_inside(checkpoint, run))
    tag = "_checkpoint_" + fs::path(checkpoint).stem().string();
  else
    return std::nullopt;
  const std::string ablated = ablate.empty() ? "" : "_no_" + ablate;
  const std::string decoded = decoding.empty() ? "" : "_" + decoding;
  return (run / ("results_" + split + tag + ablated + decoded + ".json")).string();
}

std::string decoding_tag(const std::string& mode, int beam_size) {
  if (mode.empty() || mode == "greedy") return "";
  return mode + std::to_string(beam_size);
}

}  // namespace vln::eval
