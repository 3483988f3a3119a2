# vln_add_test(NAME LABEL <unit|integration|r2r> SOURCES ... LIBS ... [R2R_SUITES])
# Tests find shared data through VLN_SHARED_DATA (default ../shared/data beside the checkout)
# and skip with a clear message when it is absent. A binary whose GoogleTest output reports a
# skip is shown as skipped in CTest's summary (GTEST_SKIP itself exits 0). R2R_SUITES: the
# binary's suites named *R2R* need the real data; they run as a second CTest entry NAME_r2r
# (label r2r) so that their skip shows without hiding the other tests' passes.
set(VLN_SHARED_DATA "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH "Real R2R data for r2r tests")
set(vln_gtest_skipped "\\[  SKIPPED \\] [0-9]+ tests?, listed below")
function(vln_add_test name)
  cmake_parse_arguments(ARG "R2R_SUITES" "LABEL" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main vln_warnings
    vln_sanitize)
  target_compile_definitions(${name} PRIVATE
    VLN_SHARED_DATA="${VLN_SHARED_DATA}" VLN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  if(ARG_R2R_SUITES)
    add_test(NAME ${name} COMMAND ${name} --gtest_filter=-*R2R*.*)
    add_test(NAME ${name}_r2r COMMAND ${name} --gtest_filter=*R2R*.*)
    set_tests_properties(${name}_r2r PROPERTIES LABELS r2r
      SKIP_REGULAR_EXPRESSION "${vln_gtest_skipped}")
  else()
    add_test(NAME ${name} COMMAND ${name})
  endif()
  set_tests_properties(${name} PROPERTIES LABELS "${ARG_LABEL}"
    SKIP_REGULAR_EXPRESSION "${vln_gtest_skipped}")
endfunction()

# Each module's tests live in tests/<module>/CMakeLists.txt (added once present).
set(vln_test_dirs core geom graph data recipe sim eval viz study)
if(VLN_WITH_EMBREE)
  list(APPEND vln_test_dirs world)
endif()
if(VLN_WITH_TORCH)
  list(APPEND vln_test_dirs models agents train interop tools)
endif()
if(TARGET vln_python)
  list(APPEND vln_test_dirs python)
endif()
foreach(dir ${vln_test_dirs})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
