vln_add_test(test_geom LABEL unit SOURCES test_angles.cpp LIBS vln::geom)
