# viz: pictures of results (trajectory maps over the navigation graph, line charts) as PNG.
vln_add_module(viz
  SOURCES pictures.cpp
  # Trajectories and the success radius come from data (data/trajectory.hpp), not eval, so the
  # world builder can write its previews through viz without the evaluator.
  PUBLIC_DEPS vln::graph vln::data vln::core
  PRIVATE_DEPS opencv_core opencv_imgproc opencv_imgcodecs)
