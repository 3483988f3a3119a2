# vln_import: trained weights from the reference code bases -> a vln run.
if(TARGET vln_train)
  vln_add_tool_library(vln_import_command SOURCES import_cli.cpp LIBS vln::interop)
  vln_add_tool(vln_import SOURCES main.cpp LIBS vln_import_command)
endif()
