# xxHash (Debian libxxhash-dev) is used header-only (XXH_INLINE_ALL in hash.cpp): no library.
# hash_avx2.cpp is the same code built for AVX2, called only where the CPU has it.
find_path(XXHASH_INCLUDE_DIR xxhash.h REQUIRED)
vln_add_module(core
  SOURCES error.cpp log.cpp progress.cpp rng.cpp io.cpp thread_pool.cpp hash.cpp hash_avx2.cpp memory.cpp revision.cpp
  PUBLIC_DEPS nlohmann_json::nlohmann_json Threads::Threads)
target_include_directories(vln_core PRIVATE ${XXHASH_INCLUDE_DIR})
# source_revision() is the commit these binaries were built from, written at every build (a
# commit made while a study runs cannot relabel binaries built before it).
set(VLN_REVISION_HEADER ${CMAKE_CURRENT_BINARY_DIR}/generated/vln_build_revision.h)
add_custom_target(vln_revision
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DOUT=${VLN_REVISION_HEADER}
          -P ${PROJECT_SOURCE_DIR}/cmake/write_revision.cmake
  BYPRODUCTS ${VLN_REVISION_HEADER}
  COMMENT "Recording the build's git revision")
add_dependencies(vln_core vln_revision)
target_include_directories(vln_core PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  set_source_files_properties(hash_avx2.cpp PROPERTIES COMPILE_OPTIONS -mavx2)
endif()
