# sim never links LibTorch (DESIGN.md section 2).
vln_add_module(sim
  SOURCES simulator.cpp panorama.cpp panoramic_env.cpp speaker_follower_env.cpp low_level_env.cpp
    teacher.cpp
    replay.cpp
  PUBLIC_DEPS vln::graph vln::geom vln::data vln::core)
