# Thin CLIs: one folder per tool (src/tools/<tool>/CMakeLists.txt), each over the libraries.
# vln_add_tool(NAME SOURCES ... LIBS ...); common/ holds what every tool shares (cli_main.hpp).
set(VLN_TOOLS_DIR ${CMAKE_CURRENT_SOURCE_DIR})
function(vln_add_tool name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} vln_warnings vln_sanitize)
  target_include_directories(${name} PRIVATE ${VLN_TOOLS_DIR})
  if(TARGET CLI11::CLI11)
    target_link_libraries(${name} PRIVATE CLI11::CLI11)
  endif()
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
  install(TARGETS ${name} RUNTIME DESTINATION bin)
endfunction()

# vln_add_tool_library(NAME SOURCES ... LIBS ...): a tool's command line as a static library
# (run_vln_<tool>(argc, argv)) that its executable and the tests driving it in-process link.
function(vln_add_tool_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_library(${name} STATIC ${ARG_SOURCES})
  target_link_libraries(${name} PUBLIC ${ARG_LIBS} PRIVATE vln_warnings vln_sanitize)
  target_include_directories(${name} PUBLIC ${VLN_TOOLS_DIR})
  if(TARGET CLI11::CLI11)
    target_link_libraries(${name} PRIVATE CLI11::CLI11)
  endif()
endfunction()

file(GLOB vln_tool_dirs LIST_DIRECTORIES true CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(dir ${vln_tool_dirs})
  if(IS_DIRECTORY ${dir} AND EXISTS ${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
