vln_add_module(core
  SOURCES error.cpp log.cpp progress.cpp rng.cpp io.cpp thread_pool.cpp
  PUBLIC_DEPS nlohmann_json::nlohmann_json Threads::Threads)
