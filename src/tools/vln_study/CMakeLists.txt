# vln_study: with/without comparisons as one command (docs/study.md). It runs vln_train and
# vln_eval, installed beside it, as processes.
if(TARGET vln_study)
  vln_add_tool(vln_study_tool SOURCES main.cpp LIBS vln::study)
  set_target_properties(vln_study_tool PROPERTIES OUTPUT_NAME vln_study)
  if(TARGET vln_train_cli AND TARGET vln_eval_tool)
    add_dependencies(vln_study_tool vln_train_cli vln_eval_tool)
  endif()
endif()
