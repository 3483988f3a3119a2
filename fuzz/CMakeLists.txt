# Fuzz targets, one per parser (docs/DESIGN.md section 6). Each target is one
# LLVMFuzzerTestOneInput in fuzz_<name>.cpp, built two ways:
#   -DVLN_FUZZ=ON (clang): fuzz_<name>, a libFuzzer binary (-fsanitize=fuzzer,address,undefined;
#                 our libraries are instrumented for coverage); fuzz/run.sh replays every seed
#                 and regression input and runs a fixed number of mutations from a fixed seed
#                 (the same verdict on every run: CI's fuzz step); fuzz/explore.sh fuzzes for a
#                 time with a random seed (developers; what it finds becomes a regression input).
#   otherwise:    fuzz_<name>_replay, the same target under a plain main() (replay_main.cpp),
#                 which CTest runs on the seeds and on every input that once crashed
#                 (fuzz/regressions/<name>/), so those stay fixed in every build.
# The parsers of LibTorch formats (checkpoints, torch.save files) are built from their own source
# files with the torch-free modules and LibTorch, not through the module libraries that hold
# them, so that the sanitizer build (VLN_WITH_TORCH OFF) compiles no agent, model or trainer.
# Seeds: fuzz/seeds/<name>/ (small, checked in), the checked-in fixtures named below, and the
# inputs vln_fuzz_make_seeds writes with our own writers (a feature cache, checkpoints).
set(VLN_FUZZ_SEED_OUT ${CMAKE_CURRENT_BINARY_DIR}/generated_seeds)
set(fixtures ${PROJECT_SOURCE_DIR}/tests/fixtures)

if(NOT VLN_WITH_TORCH)
  find_package(Torch QUIET)  # only for the LibTorch-format parsers below
endif()
set(vln_checkpoint_parser ${PROJECT_SOURCE_DIR}/src/train/checkpoint.cpp)
set(vln_torch_save_parser ${PROJECT_SOURCE_DIR}/src/interop/torch_pickle.cpp)

add_executable(vln_fuzz_make_seeds make_seeds.cpp)
target_link_libraries(vln_fuzz_make_seeds PRIVATE vln::data vln_warnings vln_sanitize)
if(TORCH_FOUND AND TARGET vln_eval)
  target_sources(vln_fuzz_make_seeds PRIVATE ${vln_checkpoint_parser})
  target_link_libraries(vln_fuzz_make_seeds PRIVATE vln::eval ${TORCH_LIBRARIES})
  target_compile_definitions(vln_fuzz_make_seeds PRIVATE VLN_FUZZ_WITH_TORCH)
endif()
add_custom_target(vln_fuzzers)
add_dependencies(vln_fuzzers vln_fuzz_make_seeds)

# vln_add_fuzzer(<name> [SOURCES <parser sources>...] LIBS ... SEEDS <files or dirs>...)
function(vln_add_fuzzer name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS;SEEDS" ${ARGN})
  set(seeds ${CMAKE_CURRENT_SOURCE_DIR}/seeds/${name} ${ARG_SEEDS})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
    list(APPEND seeds ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
  endif()
  if(VLN_FUZZ)
    set(target fuzz_${name})
    add_executable(${target} fuzz_${name}.cpp ${ARG_SOURCES})
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
    add_dependencies(vln_fuzzers ${target})
  else()
    set(target fuzz_${name}_replay)
    add_executable(${target} fuzz_${name}.cpp replay_main.cpp ${ARG_SOURCES})
    add_test(NAME ${target} COMMAND ${target} ${seeds})
    set_tests_properties(${target} PROPERTIES LABELS unit FIXTURES_REQUIRED vln_fuzz_seeds)
  endif()
  target_link_libraries(${target} PRIVATE ${ARG_LIBS} vln_warnings vln_sanitize)
  target_compile_definitions(${target} PRIVATE
    VLN_FUZZ_CONNECTIVITY="${fixtures}/graph")
  set_target_properties(${target} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
  # One line per target for fuzz/run.sh: name, then its seed files and directories.
  string(REPLACE ";" " " seed_line "${seeds}")
  set_property(GLOBAL APPEND_STRING PROPERTY VLN_FUZZ_MANIFEST "${name} ${seed_line}\n")
endfunction()

vln_add_fuzzer(connectivity LIBS vln::graph SEEDS
  ${fixtures}/graph/six_connectivity.json ${fixtures}/graph/scans.txt
  ${fixtures}/eval/world/connectivity)
vln_add_fuzzer(r2r LIBS vln::data SEEDS
  ${fixtures}/data/R2R_tiny.json ${fixtures}/data/R2R_tiny_test.json
  ${fixtures}/eval/world/R2R_val_seen.json)
vln_add_fuzzer(generated_instructions LIBS vln::data)
vln_add_fuzzer(features_tsv LIBS vln::data SEEDS ${fixtures}/data/features_tiny.tsv)
vln_add_fuzzer(feature_cache LIBS vln::data SEEDS ${VLN_FUZZ_SEED_OUT}/feature_cache)
vln_add_fuzzer(sim_replay LIBS vln::sim)
vln_add_fuzzer(sim_candidates LIBS vln::sim)
if(TARGET vln_eval)
  vln_add_fuzzer(results LIBS vln::eval SEEDS ${fixtures}/eval/results_hand.json)
endif()
file(GLOB recipes ${PROJECT_SOURCE_DIR}/recipes/*.json)
vln_add_fuzzer(recipe LIBS vln::recipe SEEDS ${recipes})
if(TORCH_FOUND AND TARGET vln_eval)
  vln_add_fuzzer(checkpoint SOURCES ${vln_checkpoint_parser} LIBS vln::eval ${TORCH_LIBRARIES}
    SEEDS ${VLN_FUZZ_SEED_OUT}/checkpoint)
  vln_add_fuzzer(torch_pickle SOURCES ${vln_torch_save_parser} LIBS vln::core ${TORCH_LIBRARIES})
endif()

get_property(manifest GLOBAL PROPERTY VLN_FUZZ_MANIFEST)
file(WRITE ${PROJECT_BINARY_DIR}/fuzz/manifest.txt "${manifest}")
if(NOT VLN_FUZZ)
  add_test(NAME fuzz_make_seeds COMMAND vln_fuzz_make_seeds
    ${fixtures}/data/features_tiny.tsv ${VLN_FUZZ_SEED_OUT})
  set_tests_properties(fuzz_make_seeds PROPERTIES LABELS unit FIXTURES_SETUP vln_fuzz_seeds)
endif()
