vln_add_test(test_core LABEL unit SOURCES test_core.cpp LIBS vln::core)
if(TARGET vln_eval_tool AND TARGET vln_sim_cli)
  # Every CLI: a JSON number beyond double range -> exit 2 naming the file and the key.
  set(vln_overflow_args ${PROJECT_SOURCE_DIR}/tests/fixtures/eval/world
    $<TARGET_FILE:vln_eval_tool> $<TARGET_FILE:vln_sim_cli>)
  if(TARGET vln_train_cli)
    list(APPEND vln_overflow_args $<TARGET_FILE:vln_train_cli>)
  endif()
  add_test(NAME test_json_overflow_cli
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/json_overflow_cli.sh ${vln_overflow_args})
  set_tests_properties(test_json_overflow_cli PROPERTIES LABELS integration)
endif()
# The build's commit as runs record it (cmake/write_revision.cmake), on a scratch repository;
# shown as skipped where git is missing.
add_test(NAME test_write_revision
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/write_revision.sh ${CMAKE_COMMAND}
          ${PROJECT_SOURCE_DIR}/cmake/write_revision.cmake)
set_tests_properties(test_write_revision PROPERTIES LABELS unit SKIP_RETURN_CODE 77)
