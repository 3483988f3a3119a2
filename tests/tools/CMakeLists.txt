# The tools' command lines driven in-process (their run_vln_<tool> libraries), with an agent the
# test registers: a fourth agent needs no change to train/ or tools/.
if(TARGET vln_train_command AND TARGET vln_eval_full_command AND TARGET vln_import_command
   AND TARGET vln_world)
  vln_add_test(test_fourth_agent LABEL integration SOURCES test_fourth_agent.cpp
    LIBS vln_train_command vln_eval_full_command vln_import_command vln::world)
endif()
