# Training recipes (torch-free): JSON recipe files and --set overrides parsed once into typed
# values, validated, with their schema.
vln_add_module(recipe
  SOURCES recipe.cpp
  PUBLIC_DEPS vln::core vln::data nlohmann_json::nlohmann_json)
