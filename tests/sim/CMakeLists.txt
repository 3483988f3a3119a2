vln_add_test(test_sim LABEL unit SOURCES test_sim.cpp LIBS vln::sim)
vln_add_test(test_sim_r2r LABEL r2r SOURCES test_sim_r2r.cpp LIBS vln::sim)
vln_add_test(test_speaker_follower_env LABEL unit SOURCES test_speaker_follower_env.cpp
  LIBS vln::sim vln::data)
vln_add_test(test_panoramic_env LABEL unit SOURCES test_panoramic_env.cpp LIBS vln::sim vln::data
  R2R_SUITES)
if(TARGET vln_sim_cli)
  # End to end: bin/vln_sim replay on real data (suite VlnSimReplayR2R) and on the fixture graph.
  vln_add_test(test_vln_sim_replay LABEL integration SOURCES test_vln_sim_replay.cpp LIBS vln::sim
    R2R_SUITES)
  target_compile_definitions(test_vln_sim_replay PRIVATE
    VLN_SIM_BINARY="$<TARGET_FILE:vln_sim_cli>")
  add_dependencies(test_vln_sim_replay vln_sim_cli)
  vln_add_test(test_vln_sim_candidates LABEL integration SOURCES test_vln_sim_candidates.cpp
    LIBS vln::sim R2R_SUITES)
  target_compile_definitions(test_vln_sim_candidates PRIVATE
    VLN_SIM_BINARY="$<TARGET_FILE:vln_sim_cli>")
  add_dependencies(test_vln_sim_candidates vln_sim_cli)
endif()
