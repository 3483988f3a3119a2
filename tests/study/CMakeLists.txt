vln_add_test(test_study LABEL unit SOURCES test_study.cpp LIBS vln::study)
# vln_study end to end on the tiny world: run, kill -9, resume, report, the report in Chromium.
if(TARGET vln_study_tool AND TARGET vln_train_cli AND TARGET vln_eval_tool AND TARGET vln_world)
  vln_add_test(test_study_cli LABEL integration SOURCES test_study_cli.cpp LIBS vln::study
    vln::world)
  target_compile_definitions(test_study_cli PRIVATE VLN_BIN_DIR="${PROJECT_BINARY_DIR}/bin")
  add_dependencies(test_study_cli vln_study_tool vln_train_cli vln_eval_tool)
endif()
