# vln_bench: one Google Benchmark binary; each area adds bench/bench_<area>.cpp. A file whose
# module is not built (e.g. world without Embree) is left out.
file(GLOB vln_bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
set(vln_bench_libs)
foreach(lib core geom graph data sim eval world models train)
  if(TARGET vln_${lib})
    list(APPEND vln_bench_libs vln::${lib})
  else()
    list(FILTER vln_bench_sources EXCLUDE REGEX "bench_${lib}[^/]*\\.cpp$")
  endif()
endforeach()
if(vln_bench_sources)
  add_executable(vln_bench ${vln_bench_sources})
  target_link_libraries(vln_bench PRIVATE ${vln_bench_libs} benchmark::benchmark_main vln_warnings)
  target_compile_definitions(vln_bench PRIVATE
    VLN_SHARED_DATA="${PROJECT_SOURCE_DIR}/../shared/data" VLN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  set_target_properties(vln_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
endif()

# Whole-process scoring time (bench/eval_process.sh): `cmake --build build --target
# bench_eval_process` builds vln_eval and vln_eval_full and prints the side-by-side medians.
if(TARGET vln_eval_tool AND TARGET vln_eval_full)
  add_custom_target(bench_eval_process
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/eval_process.sh --bin $<TARGET_FILE_DIR:vln_eval_tool>
    DEPENDS vln_eval_tool vln_eval_full USES_TERMINAL
    COMMENT "vln_eval process time (bench/eval_process.sh)")
endif()

# One feature-store load per process (bench/features_real_size.sh times it beside the reference
# Python reader at the official TSV's size).
if(TARGET vln_data)
  add_executable(vln_features_load features_load.cpp)
  target_link_libraries(vln_features_load PRIVATE vln::data vln_warnings)
  set_target_properties(vln_features_load PROPERTIES RUNTIME_OUTPUT_DIRECTORY
    ${PROJECT_BINARY_DIR}/bin)
endif()
