# The generic trainer: runtime set-up, the run directory (provenance, log, checkpoints, loading a
# run back), the loop and its validation, training curves. Agents come from vln::agents.
vln_add_module(train
  SOURCES runtime.cpp provenance.cpp run_log.cpp recipe_changes.cpp batcher.cpp checkpoint.cpp
          run_lock.cpp run_dir.cpp selection.cpp trainer.cpp curves.cpp distributed.cpp
          device_check.cpp
  PUBLIC_DEPS vln::core vln::data vln::sim vln::eval vln::viz vln::models vln::agents
              nlohmann_json::nlohmann_json ${TORCH_LIBRARIES}
  PRIVATE_DEPS ${CMAKE_DL_LIBS})
# Recorded in every run directory (run.json) beside the checkout's git revision (core).
target_compile_definitions(vln_train PRIVATE VLN_BUILD_TYPE="${CMAKE_BUILD_TYPE}")
