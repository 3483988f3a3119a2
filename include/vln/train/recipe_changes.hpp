// What `vln_train --resume` may change in a run's recipe: only keys named by --allow-change;
// accepted changes are recorded in recipe.json and run.json.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "vln/recipe/recipe.hpp"

namespace vln::train {

struct RecipeChange {
  std::string key;
  nlohmann::json old_value, new_value;
};

/// Every key whose value differs between the run's recipe.json (`saved`) and `now`.
std::vector<RecipeChange> recipe_changes(const nlohmann::json& saved, const nlohmann::json& now);

/// The changes --resume may make: only those the user named with --allow-change (which must be
/// recipe keys); any other changed key -> DataError naming it and both values.
std::vector<RecipeChange> accepted_changes(const nlohmann::json& saved, const nlohmann::json& now,
                                           const std::vector<std::string>& allowed,
                                           const std::string& recipe_path);

/// Accepted changes are kept: recipe.json becomes the new resolved recipe, and run.json's
/// "resume_changes" lists every change with the iteration it took effect at.
void record_changes(const std::string& run_dir, const recipe::Recipe& recipe,
                    const std::vector<RecipeChange>& changes, std::int64_t iteration);

}  // namespace vln::train
