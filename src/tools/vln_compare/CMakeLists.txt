if(TARGET vln_eval)
  vln_add_tool(vln_compare SOURCES main.cpp LIBS vln::eval vln::data vln::graph)
endif()
