if(NOT TARGET vln_eval)
  return()
endif()
vln_add_test(test_eval_metrics LABEL unit SOURCES test_metrics.cpp LIBS vln::eval vln::graph vln::data)
vln_add_test(test_eval_statistics LABEL unit SOURCES test_statistics.cpp LIBS vln::eval)
# Suite BleuR2R compares with NLTK (Debian python3-nltk, /usr/bin/python3) on the real val splits.
vln_add_test(test_eval_bleu LABEL unit SOURCES test_bleu.cpp LIBS vln::eval vln::data
  nlohmann_json::nlohmann_json R2R_SUITES)
vln_add_test(test_eval_r2r LABEL r2r SOURCES test_eval_r2r.cpp LIBS vln::eval vln::sim vln::graph
  vln::data)
if(TARGET vln_eval_tool)
  # vln_eval end to end; --run and --draw go through vln_eval_full, which vln_eval starts.
  # Suite EvalCliR2R runs the panoramic teacher on the real val splits (test_eval_cli_r2r).
  vln_add_test(test_eval_cli LABEL integration SOURCES test_eval_cli.cpp LIBS vln::core R2R_SUITES)
  target_compile_definitions(test_eval_cli PRIVATE VLN_EVAL_BIN="$<TARGET_FILE:vln_eval_tool>"
    VLN_EVAL_FULL_BIN="$<TARGET_FILE:vln_eval_full>")
  add_dependencies(test_eval_cli vln_eval_tool vln_eval_full)
  if(TARGET vln_train)
    target_compile_definitions(test_eval_cli PRIVATE VLN_EVAL_FULL_HAS_TORCH=1)
  endif()
  vln_add_test(test_compare_cli LABEL integration SOURCES test_compare_cli.cpp LIBS vln::core)
  target_compile_definitions(test_compare_cli PRIVATE VLN_EVAL_BIN="$<TARGET_FILE:vln_eval_tool>"
    VLN_COMPARE_BIN="$<TARGET_FILE:vln_compare>")
  add_dependencies(test_compare_cli vln_eval_tool vln_compare)
  if(TARGET vln_train_cli)
    # vln_eval --run end to end: vln_train trains a tiny run on the fixture world first.
    vln_add_test(test_eval_run LABEL integration SOURCES test_eval_run.cpp LIBS vln::core
      nlohmann_json::nlohmann_json)
    target_compile_definitions(test_eval_run PRIVATE VLN_EVAL_BIN="$<TARGET_FILE:vln_eval_tool>"
      VLN_TRAIN_BIN="$<TARGET_FILE:vln_train_cli>" VLN_COMPARE_BIN="$<TARGET_FILE:vln_compare>")
    add_dependencies(test_eval_run vln_eval_tool vln_eval_full vln_train_cli vln_compare)
  endif()
endif()
