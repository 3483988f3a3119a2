# eval: R2R metrics, results files, reports, reference agents. Never links LibTorch.
if(NOT TARGET vln_graph OR NOT TARGET vln_sim)
  message(STATUS "vln eval: skipped until the graph and sim modules are present")
  return()
endif()
vln_add_module(eval
  SOURCES results.cpp metrics.cpp report.cpp reference_agents.cpp bleu.cpp statistics.cpp
  PUBLIC_DEPS vln::graph vln::data vln::core
  PRIVATE_DEPS vln::sim vln::geom)
