vln_add_test(test_recipe LABEL unit SOURCES test_recipe.cpp LIBS vln::train)
# The trainer tests build the synthetic tiny world in a temp dir (needs the world module).
if(TARGET vln_world)
  vln_add_test(test_trainer LABEL integration SOURCES test_trainer.cpp LIBS vln::train vln::world)
endif()
