// Where a run came from, recorded in run.json: the checkout's git revision and the build
// (compiler, build type, LibTorch version and CPU capability, BLAS, threads, device).
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "vln/agents/agent.hpp"
#include "vln/agents/workspace.hpp"
#include "vln/recipe/recipe.hpp"

namespace vln::train {

/// HEAD of the source checkout this library was built from, read when called ("unknown"
/// outside a git checkout).
std::string git_revision();

/// The build and runtime facts a rerun elsewhere is compared against.
nlohmann::json build_info(const recipe::Recipe& recipe);

/// What every run.json records of a run's origin, whoever made it (the trainer, vln_import):
/// seed, git revision, build, command line, recipe source, agent kind and signature, the
/// dataset, connectivity and feature paths, and the parameter count.
nlohmann::json run_origin(const agents::Workspace& ws, agents::Agent& agent,
                          const std::string& command_line);

}  // namespace vln::train
