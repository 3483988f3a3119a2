vln_add_test(test_graph LABEL unit SOURCES test_graph.cpp LIBS vln::graph)
vln_add_test(test_graph_r2r LABEL r2r SOURCES test_graph_r2r.cpp LIBS vln::graph)
