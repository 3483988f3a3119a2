# xxHash (Debian libxxhash-dev) is used header-only (XXH_INLINE_ALL in hash.cpp): no library.
# hash_avx2.cpp is the same code built for AVX2, called only where the CPU has it.
find_path(XXHASH_INCLUDE_DIR xxhash.h REQUIRED)
vln_add_module(core
  SOURCES error.cpp log.cpp progress.cpp rng.cpp io.cpp thread_pool.cpp hash.cpp hash_avx2.cpp memory.cpp revision.cpp
  PUBLIC_DEPS nlohmann_json::nlohmann_json Threads::Threads)
target_include_directories(vln_core PRIVATE ${XXHASH_INCLUDE_DIR})
# source_revision() asks git about this checkout.
target_compile_definitions(vln_core PRIVATE VLN_CORE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  set_source_files_properties(hash_avx2.cpp PROPERTIES COMPILE_OPTIONS -mavx2)
endif()
