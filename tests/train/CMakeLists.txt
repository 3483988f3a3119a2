vln_add_test(test_selection LABEL unit SOURCES test_selection.cpp LIBS vln::train)
# The trainer tests build the synthetic tiny world in a temp dir (needs the world module).
if(TARGET vln_world)
  vln_add_test(test_trainer LABEL integration SOURCES test_trainer.cpp LIBS vln::decode vln::world
    R2R_SUITES)
  vln_add_test(test_speaker_follower_training LABEL integration
    SOURCES test_speaker_follower_training.cpp LIBS vln::decode vln::world)
endif()
if(TARGET vln_train_cli)
  vln_add_test(test_train_cli LABEL integration SOURCES test_train_cli.cpp LIBS)
  target_compile_definitions(test_train_cli PRIVATE VLN_TRAIN_BIN="$<TARGET_FILE:vln_train_cli>")
  add_dependencies(test_train_cli vln_train_cli)
  # The signal test trains on the tiny world (tests/common/tiny_world.hpp).
  if(TARGET vln_world)
    target_link_libraries(test_train_cli PRIVATE vln::world)
    target_compile_definitions(test_train_cli PRIVATE VLN_WITH_WORLD=1)
  endif()
endif()
# The Speaker-Follower pipeline script resumes after an interruption in every stage.
if(TARGET vln_train_cli AND TARGET vln_world_tool AND TARGET vln_augment AND TARGET vln_eval_full)
  add_test(NAME test_sf_pipeline_resume
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/sf_pipeline_resume.sh ${PROJECT_BINARY_DIR}
      ${PROJECT_SOURCE_DIR})
  set_tests_properties(test_sf_pipeline_resume PROPERTIES LABELS integration)
endif()
# Data-parallel training: vln_train ranks over Gloo on 127.0.0.1 (tiny world).
if(TARGET vln_train_cli AND TARGET vln_world)
  vln_add_test(test_distributed LABEL integration SOURCES test_distributed.cpp
    LIBS vln::decode vln::world)
  target_compile_definitions(test_distributed PRIVATE
    VLN_TRAIN_BIN="$<TARGET_FILE:vln_train_cli>" VLN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_dependencies(test_distributed vln_train_cli)
  vln_add_test(test_device LABEL integration SOURCES test_device.cpp LIBS vln::decode vln::world)
endif()
