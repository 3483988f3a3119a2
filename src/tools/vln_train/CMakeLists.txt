# vln_train: the target is vln_train_cli because the train module's library is vln_train.
if(TARGET vln_train)
  vln_add_tool_library(vln_train_command SOURCES train_cli.cpp launcher.cpp LIBS vln::train)
  vln_add_tool(vln_train_cli SOURCES main.cpp LIBS vln_train_command)
  set_target_properties(vln_train_cli PROPERTIES OUTPUT_NAME vln_train)
endif()
