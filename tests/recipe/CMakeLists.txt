vln_add_test(test_recipe LABEL unit SOURCES test_recipe.cpp LIBS vln::recipe)
