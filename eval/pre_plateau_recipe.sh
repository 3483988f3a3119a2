# Sourced by the per-agent study scripts of eval/: the recipe file a run of RECIPE was measured
# with. Issue 27 moved the shipped recipes to their plateau budgets and kept the budgets these
# tables were measured at as recipes/<recipe>_i<iters>.json; a recipe whose budget did not
# change has no such file and is used as it is.
#   recipe_file RECIPE   -> recipes/RECIPE_iN.json if it exists, else recipes/RECIPE.json
recipe_file() {
  local kept
  kept=$(compgen -G "recipes/$1_i[0-9]*.json" | head -n 1 || true)
  echo "${kept:-recipes/$1.json}"
}
export -f recipe_file  # for the scripts' xargs workers
