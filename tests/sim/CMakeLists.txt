vln_add_test(test_sim LABEL unit SOURCES test_sim.cpp LIBS vln::sim)
vln_add_test(test_sim_r2r LABEL r2r SOURCES test_sim_r2r.cpp LIBS vln::sim)
if(TARGET vln_sim_cli)
  # End to end: runs bin/vln_sim replay on real data.
  vln_add_test(test_vln_sim_replay LABEL r2r SOURCES test_vln_sim_replay.cpp LIBS vln::sim)
  target_compile_definitions(test_vln_sim_replay PRIVATE
    VLN_SIM_BINARY="$<TARGET_FILE:vln_sim_cli>")
  add_dependencies(test_vln_sim_replay vln_sim_cli)
endif()
