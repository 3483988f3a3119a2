#include "vln/eval/results.hpp"

#include <algorithm>
#include <filesystem>
#include <iterator>
#include <nlohmann/json.hpp>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/json.hpp"
#include "vln/core/json_records.hpp"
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

// The fast reader's format (core/json_records.hpp): instr_id and trajectory, a non-empty list
// of [viewpoint, heading, elevation] points (numbers as get<double>() converts them); any other
// key is skipped, as the checked reader does.
class ResultsFormat {
 public:
  explicit ResultsFormat(std::vector<AgentResult>& out) : out_(out) {}

  int field(const std::string& key) const {
    if (key == "instr_id") return kInstrId;
    if (key == "trajectory") return kTrajectory;
    return -1;
  }
  unsigned required() const { return 1u << kInstrId | 1u << kTrajectory; }
  void begin_record() { out_.emplace_back(); }
  bool end_record(unsigned /*seen*/) { return true; }

  bool string_value(int field, int depth, const std::string& value) {
    if (field == kInstrId && depth == 0) {
      out_.back().instr_id = value;
      return true;
    }
    if (field != kTrajectory || depth != 2 || coordinate_ != 0) return false;
    points_.back().viewpoint = value;
    ++coordinate_;
    return true;
  }
  bool number_value(int field, int depth, double value, const std::int64_t* /*integer*/) {
    if (field != kTrajectory || depth != 2) return false;
    if (coordinate_ == 1)
      points_.back().heading = value;
    else if (coordinate_ == 2)
      points_.back().elevation = value;
    else
      return false;
    ++coordinate_;
    return true;
  }
  bool bool_value(int, int, bool) { return false; }
  bool open_list(int field, int depth) {
    if (field != kTrajectory) return false;
    if (depth == 0) {
      points_.clear();
      return true;
    }
    if (depth != 1) return false;
    points_.emplace_back();
    coordinate_ = 0;
    return true;
  }
  bool close_list(int /*field*/, int depth) {
    if (depth == 1) return coordinate_ == 3;  // a point ended
    if (points_.empty()) return false;
    out_.back().trajectory.assign(std::make_move_iterator(points_.begin()),
                                  std::make_move_iterator(points_.end()));
    return true;
  }

 private:
  static constexpr int kInstrId = 0, kTrajectory = 1;
  std::vector<AgentResult>& out_;
  int coordinate_ = 0;  // index of the next value in the current point
  // The trajectory being read; kept across entries so that each result's trajectory is
  // allocated once, at its final size.
  std::vector<TrajectoryPoint> points_;
};

}  // namespace

std::vector<AgentResult> parse_results(std::string_view text, const std::string& source) {
  std::vector<AgentResult> out;
  ResultsFormat format(out);
  if (json::read_records(text, format)) return out;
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
