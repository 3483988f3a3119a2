# EnvDrop's RL arithmetic on hand-made transitions (torch-free source).
vln_add_test(test_envdrop_a2c LABEL unit SOURCES test_envdrop_a2c.cpp LIBS vln::agents)
# The agents on a tiny synthetic world built in a temp dir (needs the world module).
if(TARGET vln_world)
  vln_add_test(test_agents LABEL integration SOURCES test_agents.cpp LIBS vln::agents vln::world)
  vln_add_test(test_follower LABEL integration SOURCES test_follower.cpp
    LIBS vln::agents vln::decode vln::world)
  vln_add_test(test_follower_search LABEL integration SOURCES test_follower_search.cpp
    LIBS vln::agents vln::decode vln::world)
  vln_add_test(test_envdrop LABEL integration SOURCES test_envdrop.cpp
    LIBS vln::agents vln::decode vln::world)
  vln_add_test(test_speaker LABEL integration SOURCES test_speaker.cpp
    LIBS vln::agents vln::decode vln::world)
  vln_add_test(test_envdrop_speaker LABEL integration SOURCES test_envdrop_speaker.cpp
    LIBS vln::agents vln::decode vln::world)
endif()
