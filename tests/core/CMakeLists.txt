vln_add_test(test_core LABEL unit SOURCES test_core.cpp LIBS vln::core)
