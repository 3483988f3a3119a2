# The target is vln_sim_cli because vln_sim is the sim library; the binary is bin/vln_sim.
vln_add_tool(vln_sim_cli SOURCES main.cpp LIBS vln::sim)
set_target_properties(vln_sim_cli PROPERTIES OUTPUT_NAME vln_sim)
