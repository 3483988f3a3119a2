if(TARGET vln_world)
  vln_add_test(test_world LABEL unit SOURCES test_world.cpp
    LIBS vln::world vln::graph vln::data vln::core vln::geom)
  if(TARGET vln_world_tool)
    add_dependencies(test_world vln_world_tool)
    target_compile_definitions(test_world PRIVATE VLN_WORLD_TOOL="$<TARGET_FILE:vln_world_tool>")
  endif()
endif()
