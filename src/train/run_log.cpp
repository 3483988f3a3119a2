#include "vln/train/run_log.hpp"

#include <limits>
#include <sstream>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"

namespace vln::train {

using nlohmann::json;

std::optional<ValidationScore> restore_selected(const json& trainer, const std::string& path) {
  try {
    auto it = trainer.find("selected");
    if (it != trainer.end() && it->is_object()) return ValidationScore::from_json(*it);
    if (trainer.value("best_sr", -1.0) < 0) return std::nullopt;
    ValidationScore old;
    old.iteration = trainer.value("best_iteration", std::int64_t{0});
    old.success_rate = trainer.value("best_sr", -1.0);
    old.nav_error = std::numeric_limits<double>::infinity();
    return old;
  } catch (const json::exception& e) {
    throw DataError(path, "checkpoint", "trainer.selected",
                    std::string("malformed selection state: ") + e.what());
  }
}

std::optional<std::pair<std::int64_t, double>> restore_best_loss(const json& trainer,
                                                                 const std::string& path) {
  auto it = trainer.find("best_loss");
  if (it == trainer.end()) return std::nullopt;
  try {
    return std::make_pair(it->at("iteration").get<std::int64_t>(), it->at("nll").get<double>());
  } catch (const json::exception& e) {
    throw DataError(path, "checkpoint", "trainer.best_loss",
                    std::string("malformed best-loss state: ") + e.what());
  }
}

json selection_record(const std::string& split, const ValidationScore& selected,
                      const ValidationScore& last) {
  json record = {{"type", "selection"},
                 {"iter", last.iteration},
                 {"split", split},
                 {"rule", selection_rule(selected)},
                 {"selected", selected.to_json()},
                 {"last", last.to_json()}};
  if (selected.bleu < 0)
    record["selected_sr_standard_error"] =
        success_rate_standard_error(selected.success_rate, selected.episodes);
  return record;
}

JsonlLog::JsonlLog(const std::string& path, bool resume, std::int64_t keep_through) : path_(path) {
  if (resume && io::exists(path)) {
    std::istringstream in(io::read_file(path));
    std::string line, kept;
    while (std::getline(in, line)) {
      auto j = json::parse(line, nullptr, false);
      // A finished run's closing selection record is written anew when the run continues.
      if (j.is_discarded() || j.value("iter", std::int64_t{0}) > keep_through ||
          j.value("type", "") == "selection")
        continue;
      kept += line + "\n";
    }
    io::write_file_atomic(path, kept);
  } else {
    io::write_file_atomic(path, "");
  }
  out_.open(path, std::ios::app);
  if (!out_) throw DataError(path, "", "", "cannot open the log for writing");
}

void JsonlLog::write(const json& record) {
  out_ << record.dump() << "\n";
  out_.flush();
}

json summary_json(const eval::Summary& s) {
  return {{"episodes", s.episodes}, {"sr", s.success_rate},
          {"spl", s.spl},           {"ne", s.nav_error},
          {"osr", s.oracle_rate},   {"tl", s.trajectory_length},
          {"steps", s.steps},       {"ndtw", s.ndtw},
          {"sdtw", s.sdtw},         {"cls", s.cls}};
}

}  // namespace vln::train
