if(TARGET vln_world)
  vln_add_test(test_world LABEL unit SOURCES test_world.cpp
    LIBS vln::world vln::graph vln::data vln::core vln::geom)
  if(TARGET vln_world_tool)
    add_dependencies(test_world vln_world_tool)
    target_compile_definitions(test_world PRIVATE VLN_WORLD_TOOL="$<TARGET_FILE:vln_world_tool>")
  endif()
endif()
if(TARGET vln_world_tool)
  vln_add_test(test_vln_world_cli LABEL integration SOURCES test_vln_world_cli.cpp LIBS vln::core vln::world)
  add_dependencies(test_vln_world_cli vln_world_tool)
  target_compile_definitions(test_vln_world_cli PRIVATE
    VLN_WORLD_TOOL="$<TARGET_FILE:vln_world_tool>")
endif()
