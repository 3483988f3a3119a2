vln_add_module(geom SOURCES angles.cpp PUBLIC_DEPS vln::core)
