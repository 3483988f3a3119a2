vln_add_test(test_models LABEL unit SOURCES test_models.cpp test_fast_paths.cpp LIBS vln::models)
