#include "vln/train/recipe_changes.hpp"

#include <algorithm>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"

namespace vln::train {

using nlohmann::json;
using recipe::default_recipe;

void record_changes(const std::string& run_dir, const recipe::Recipe& recipe,
                    const std::vector<RecipeChange>& changes, std::int64_t iteration) {
  io::write_file_atomic(run_dir + "/recipe.json", recipe.resolved.dump(2) + "\n");
  const std::string run_path = run_dir + "/run.json";
  json run = io::exists(run_path) ? io::read_json(run_path) : json::object();
  if (!run.contains("resume_changes") || !run["resume_changes"].is_array())
    run["resume_changes"] = json::array();
  for (const auto& change : changes) {
    run["resume_changes"].push_back({{"key", change.key},
                                     {"old", change.old_value},
                                     {"new", change.new_value},
                                     {"iteration", iteration}});
    VLN_INFO("--allow-change " << change.key << ": " << change.old_value.dump() << " -> "
                               << change.new_value.dump() << " from iteration " << iteration);
  }
  io::write_file_atomic(run_path, run.dump(2) + "\n");
}

std::vector<RecipeChange> recipe_changes(const json& saved, const json& now) {
  std::vector<RecipeChange> out;
  for (const auto& [section, values] : now.items()) {
    if (!values.is_object()) {
      if (saved.value(section, json()) != values)
        out.push_back({section, saved.value(section, json()), values});
      continue;
    }
    const json old_values = saved.value(section, json::object());
    for (const auto& [key, v] : values.items())
      if (old_values.value(key, json()) != v)
        out.push_back({section + "." + key, old_values.value(key, json()), v});
  }
  return out;
}

std::vector<RecipeChange> accepted_changes(const json& saved, const json& now,
                                           const std::vector<std::string>& allowed,
                                           const std::string& recipe_path) {
  const json defaults = default_recipe();
  for (const auto& key : allowed) {
    auto dot = key.find('.');
    const bool known = dot == std::string::npos
                           ? defaults.contains(key) && !defaults[key].is_object()
                           : defaults.contains(key.substr(0, dot)) &&
                                 defaults[key.substr(0, dot)].contains(key.substr(dot + 1));
    if (!known)
      throw DataError("--allow-change", key, key, "not a recipe key (vln_train --schema)");
  }
  auto changes = recipe_changes(saved, now);
  for (const auto& change : changes)
    if (std::find(allowed.begin(), allowed.end(), change.key) == allowed.end())
      throw DataError(recipe_path, "", change.key,
                      "is " + change.old_value.dump() + " in the run but " +
                          change.new_value.dump() +
                          " in the recipe/--set given to --resume; pass --allow-change " +
                          change.key + " to resume with the new value");
  return changes;
}

}  // namespace vln::train
