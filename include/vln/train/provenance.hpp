// Where a run came from, recorded in run.json: the checkout's git revision and the build
// (compiler, build type, LibTorch version and CPU capability, BLAS, threads, device).
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "vln/agents/recipe.hpp"

namespace vln::train {

/// HEAD of the source checkout this library was built from, read when called ("unknown"
/// outside a git checkout).
std::string git_revision();

/// The build and runtime facts a rerun elsewhere is compared against.
nlohmann::json build_info(const agents::Recipe& recipe);

}  // namespace vln::train
