vln_add_module(world
  SOURCES house.cpp ray_caster.cpp render.cpp features.cpp navigation.cpp instructions.cpp
          builder.cpp preview.cpp stats.cpp
  PUBLIC_DEPS vln::core vln::geom vln::graph vln::data
  PRIVATE_DEPS vln::viz embree opencv_core opencv_imgproc)
