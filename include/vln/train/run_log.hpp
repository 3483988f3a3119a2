// log.jsonl: one JSON record per line (train iterations, validations, recipe changes, the
// closing selection), and the records the trainer writes into it.
#pragma once

#include <cstdint>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>

#include "vln/eval/metrics.hpp"
#include "vln/train/selection.hpp"

namespace vln::train {

/// Append-only JSONL log. On resume, lines after the checkpoint's iteration (written by the
/// interrupted run after its last checkpoint) and the closing selection record are dropped, so
/// the log reads as one clean run.
class JsonlLog {
 public:
  JsonlLog(const std::string& path, bool resume, std::int64_t keep_through);
  void write(const nlohmann::json& record);

 private:
  std::string path_;
  std::ofstream out_;
};

/// A validation summary as logged: episodes, sr, spl, ne, osr, tl, steps, ndtw, sdtw, cls.
nlohmann::json summary_json(const eval::Summary& summary);

/// A speaker's best validation NLL (iteration, NLL per token) from a checkpoint's trainer
/// state; nullopt when it holds none; malformed -> DataError naming `path`.
std::optional<std::pair<std::int64_t, double>> restore_best_loss(const nlohmann::json& trainer,
                                                                 const std::string& path);
/// The selected validation of a checkpoint's trainer state; checkpoints written before the
/// selection rule kept only the SR, which then wins ties on nothing (NE unknown).
std::optional<ValidationScore> restore_selected(const nlohmann::json& trainer,
                                                const std::string& path);

/// log.jsonl's closing record: the selected checkpoint beside the last validated one, and why.
nlohmann::json selection_record(const std::string& split, const ValidationScore& selected,
                                const ValidationScore& last);

}  // namespace vln::train
