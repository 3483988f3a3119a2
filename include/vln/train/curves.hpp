// curves.png: a run's log.jsonl drawn as pictures.
#pragma once

#include <string>

namespace vln::train {

/// Draws a run's log.jsonl as a picture: one panel per named loss term of the agent (the
/// train records' "terms", trailing mean) and greedy validation SR and SPL (%) per split. A
/// line that is not a log record -> DataError naming the log and the line.
void write_training_curves(const std::string& log_path, const std::string& png_path);

}  // namespace vln::train
