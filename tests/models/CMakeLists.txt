vln_add_test(test_models LABEL unit SOURCES test_models.cpp LIBS vln::models)
