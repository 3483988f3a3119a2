# Training: recipes (torch-free), checkpoints, environment batches, the Seq2Seq trainer.
vln_add_module(train
  SOURCES recipe.cpp checkpoint.cpp env.cpp run_lock.cpp selection.cpp trainer.cpp
  PUBLIC_DEPS vln::core vln::data vln::sim vln::eval vln::viz vln::models nlohmann_json::nlohmann_json
              ${TORCH_LIBRARIES}
  PRIVATE_DEPS ${CMAKE_DL_LIBS})
# Recorded in every run directory (run.json): the checkout's git revision and the build type.
target_compile_definitions(vln_train PRIVATE VLN_TRAIN_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  VLN_BUILD_TYPE="${CMAKE_BUILD_TYPE}")
