# Two executables, one command line (eval_cli.cpp):
#   vln_eval       (target vln_eval_tool: the library target of the eval module is vln_eval)
#                  scores results files and reference agents; links neither LibTorch nor OpenCV,
#                  so a scoring process starts in milliseconds (tests/eval checks its ELF NEEDED)
#   vln_eval_full  (its command line: library vln_eval_full_command, which tests link too)
#                  adds --draw (viz, OpenCV) and, with the train module, --run (LibTorch);
#                  vln_eval execs it from its own directory for those options.
if(TARGET vln_eval)
  vln_add_tool(vln_eval_tool SOURCES main.cpp eval_cli.cpp LIBS vln::eval vln::data vln::graph)
  set_target_properties(vln_eval_tool PROPERTIES OUTPUT_NAME vln_eval)
  set(vln_eval_full_sources full_extensions.cpp eval_cli.cpp draw.cpp)
  set(vln_eval_full_libs vln::eval vln::viz vln::data vln::graph)
  if(TARGET vln_train)
    list(APPEND vln_eval_full_sources trained_run.cpp)
    list(APPEND vln_eval_full_libs vln::decode)
  endif()
  vln_add_tool_library(vln_eval_full_command SOURCES ${vln_eval_full_sources}
    LIBS ${vln_eval_full_libs})
  if(TARGET vln_train)
    target_compile_definitions(vln_eval_full_command PUBLIC VLN_HAVE_TRAIN=1)
  endif()
  vln_add_tool(vln_eval_full SOURCES full_main.cpp LIBS vln_eval_full_command)
  # `vln_eval --run/--draw` needs its sibling: build them together.
  add_dependencies(vln_eval_tool vln_eval_full)
endif()
