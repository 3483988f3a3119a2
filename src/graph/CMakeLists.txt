vln_add_module(graph
  SOURCES nav_graph.cpp connectivity_io.cpp
  PUBLIC_DEPS vln::core
  PRIVATE_DEPS Boost::boost)
