# xxHash (Debian libxxhash-dev) is used header-only (XXH_INLINE_ALL in hash.cpp): no library.
find_path(XXHASH_INCLUDE_DIR xxhash.h REQUIRED)
vln_add_module(core
  SOURCES error.cpp log.cpp progress.cpp rng.cpp io.cpp thread_pool.cpp hash.cpp memory.cpp
  PUBLIC_DEPS nlohmann_json::nlohmann_json Threads::Threads)
target_include_directories(vln_core PRIVATE ${XXHASH_INCLUDE_DIR})
