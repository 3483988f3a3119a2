// A run directory's agent loaded back: its recipe, its saved tokenizer and a checkpoint - what
// decoding, back-translation and a resumed training read.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "vln/agents/agent.hpp"
#include "vln/agents/workspace.hpp"

namespace vln::train {

/// A run's agent with a checkpoint loaded, ready to decode.
struct LoadedRun {
  std::unique_ptr<agents::Workspace> workspace;  ///< the agent refers to it: keep together
  std::unique_ptr<agents::Agent> agent;
  std::string checkpoint_path;
  std::int64_t checkpoint_iteration = 0;
};

/// Loads `run_dir`'s recipe (with `overrides`, "section.key=value"), its saved tokenizer and the
/// checkpoint "best" (or "") = checkpoints/best_val_unseen.pt, "last", or a path. DataError: not
/// a run, no such checkpoint, a checkpoint that does not match.
LoadedRun load_run(const std::string& run_dir, const std::string& checkpoint,
                   const std::vector<std::string>& overrides = {});

}  // namespace vln::train
