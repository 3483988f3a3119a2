# The library target of the world module is already called vln_world, so the tool's target is
# vln_world_tool; the binary is still <build>/bin/vln_world.
if(TARGET vln_world)
  vln_add_tool(vln_world_tool SOURCES main.cpp LIBS vln::world)
  set_target_properties(vln_world_tool PROPERTIES OUTPUT_NAME vln_world)
endif()
