# vln_import: trained weights from the reference code bases -> a vln run.
if(TARGET vln_train)
  vln_add_tool(vln_import SOURCES main.cpp LIBS vln::interop)
endif()
