# Python modules (pybind11; no LibTorch): one extension `vln` (scoring, feature store, candidate
# lists, and vln.mattersim) plus MatterSim.py, which re-exports vln.mattersim as `import
# MatterSim`. Both land in <build>/python; scripts/setup.sh puts that folder on python3's path
# with a .pth file, `cmake --install` copies them into VLN_PYTHON_INSTALL_DIR.
#
# Debian's /usr/bin/python3 is the interpreter setup.sh installs python3-numpy for; another
# python3 earlier on PATH (pyenv, a venv) is used only when asked for (-DPython3_EXECUTABLE=...).
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python3 COMPONENTS Interpreter Development.Module)
find_package(pybind11 2.6 CONFIG)
if(NOT Python3_FOUND OR NOT pybind11_FOUND)
  message(FATAL_ERROR "vln python: needs python3-dev and pybind11-dev (scripts/setup.sh installs "
    "them); or configure with -DVLN_WITH_PYTHON=OFF")
endif()

set(VLN_PYTHON_DIR ${PROJECT_BINARY_DIR}/python CACHE INTERNAL "where the built modules are")
# NO_EXTRAS: no LTO or stripping (the vln libraries are ordinary static archives).
pybind11_add_module(vln_python MODULE NO_EXTRAS
  module.cpp errors.cpp json_python.cpp mattersim.cpp scoring.cpp features.cpp candidates.cpp)
target_link_libraries(vln_python PRIVATE vln::sim vln::eval vln::data vln::graph vln::core
  vln_warnings)
target_compile_definitions(vln_python PRIVATE VLN_VERSION="${PROJECT_VERSION}")
set_target_properties(vln_python PROPERTIES OUTPUT_NAME vln
  LIBRARY_OUTPUT_DIRECTORY ${VLN_PYTHON_DIR})
configure_file(MatterSim.py ${VLN_PYTHON_DIR}/MatterSim.py COPYONLY)

# Debian's python3 reads local installs from <prefix>/lib/python3.X/dist-packages
# (/usr/local/lib/python3.11/dist-packages for the default prefix).
set(VLN_PYTHON_INSTALL_DIR
  "lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/dist-packages"
  CACHE STRING "Where cmake --install puts the Python modules (relative to the prefix)")
install(TARGETS vln_python LIBRARY DESTINATION ${VLN_PYTHON_INSTALL_DIR})
install(FILES ${VLN_PYTHON_DIR}/MatterSim.py DESTINATION ${VLN_PYTHON_INSTALL_DIR})
set(VLN_PYTHON_EXECUTABLE ${Python3_EXECUTABLE} CACHE INTERNAL "python3 the modules are built for")
