cmake_minimum_required(VERSION 3.18)
project(vln VERSION 0.1.0 LANGUAGES C CXX)

# ---- Options (namespaced, see DESIGN.md section 5) -------------------------------------------
option(VLN_BUILD_TESTS "Build the unit/integration tests" ${PROJECT_IS_TOP_LEVEL})
option(VLN_BUILD_TOOLS "Build the command-line tools" ${PROJECT_IS_TOP_LEVEL})
option(VLN_BUILD_BENCH "Build vln_bench" ${PROJECT_IS_TOP_LEVEL})
option(VLN_WITH_TORCH "Build the LibTorch modules (models, train) and tools that need them" ON)
option(VLN_WITH_EMBREE "Build the synthetic world builder (Embree 3)" ON)
option(VLN_WITH_PYTHON "Build the Python modules MatterSim and vln (pybind11; src/python)" ON)
set(VLN_SANITIZE "" CACHE STRING "Sanitizers for our own code, e.g. 'address,undefined'")
option(VLN_FUZZ "Build the libFuzzer targets in fuzz/ (clang; sanitizes with address,undefined)" OFF)
option(VLN_PRECOMPILE_TORCH
  "One precompiled <torch/torch.h> for every target that links LibTorch (3x faster builds with clang)"
  ON)
if(VLN_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "VLN_FUZZ needs clang (e.g. -DCMAKE_CXX_COMPILER=clang++)")
  endif()
  if(NOT VLN_SANITIZE)
    set(VLN_SANITIZE address,undefined)
  endif()
endif()

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
include(GNUInstallDirs)

# ---- Warnings and sanitizers as INTERFACE targets: linked by our targets only ---------------
add_library(vln_warnings INTERFACE)
target_compile_options(vln_warnings INTERFACE -Wall -Wextra -Wpedantic -Werror
  -Wno-error=deprecated-declarations)
add_library(vln_sanitize INTERFACE)
if(VLN_SANITIZE)
  target_compile_options(vln_sanitize INTERFACE -fsanitize=${VLN_SANITIZE} -fno-omit-frame-pointer
    -fno-sanitize-recover=all)
  target_link_options(vln_sanitize INTERFACE -fsanitize=${VLN_SANITIZE})
endif()
if(VLN_FUZZ)
  # Coverage instrumentation for libFuzzer in every library of ours; fuzz/ links the driver.
  target_compile_options(vln_sanitize INTERFACE -fsanitize=fuzzer-no-link)
endif()

# ---- Third-party packages (all Debian; scripts/setup.sh installs them) ----------------------
find_package(Threads REQUIRED)
find_package(nlohmann_json 3.9 REQUIRED)
find_package(Boost 1.74 REQUIRED)          # header-only Boost.Graph
find_package(CLI11 QUIET CONFIG)
find_package(PkgConfig REQUIRED)
pkg_check_modules(SENTENCEPIECE REQUIRED IMPORTED_TARGET sentencepiece)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
if(VLN_WITH_EMBREE)
  find_package(embree 3 REQUIRED)
endif()
if(VLN_WITH_TORCH)
  find_package(Torch REQUIRED)
endif()

# Helper: one library per module, folder = namespace = target.
function(vln_add_module name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(vln_${name} ${ARG_SOURCES})
  add_library(vln::${name} ALIAS vln_${name})
  target_include_directories(vln_${name} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
  target_link_libraries(vln_${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS}
    $<BUILD_INTERFACE:vln_warnings> $<BUILD_INTERFACE:vln_sanitize>)
  set_target_properties(vln_${name} PROPERTIES EXPORT_NAME ${name})
  set_property(GLOBAL APPEND PROPERTY VLN_MODULES vln_${name})
endfunction()

# ---- Modules, in dependency order (arrows point one way) ------------------------------------
# A module folder joins the build once it has a CMakeLists.txt.
foreach(module core geom graph data recipe sim eval viz study)
  if(EXISTS ${PROJECT_SOURCE_DIR}/src/${module}/CMakeLists.txt)
    add_subdirectory(src/${module})
  endif()
endforeach()
if(VLN_WITH_EMBREE AND EXISTS ${PROJECT_SOURCE_DIR}/src/world/CMakeLists.txt)
  add_subdirectory(src/world)
endif()
if(VLN_WITH_TORCH)
  foreach(module models agents train decode interop)
    if(EXISTS ${PROJECT_SOURCE_DIR}/src/${module}/CMakeLists.txt)
      add_subdirectory(src/${module})
    endif()
  endforeach()
endif()
if(VLN_WITH_PYTHON AND VLN_SANITIZE)
  # A sanitized extension cannot be loaded by a plain python3 (the ASan runtime must come first).
  message(STATUS "vln python: skipped in a sanitizer build (VLN_SANITIZE=${VLN_SANITIZE})")
elseif(VLN_WITH_PYTHON AND TARGET vln_eval)
  add_subdirectory(src/python)
endif()
if(VLN_BUILD_TOOLS)
  add_subdirectory(src/tools)
endif()
if(VLN_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
if(VLN_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(VLN_BUILD_TESTS OR VLN_FUZZ)
  add_subdirectory(fuzz)
endif()

# ---- One precompiled LibTorch header, reused by every target that links LibTorch -------------
# Parsing <torch/torch.h> is most of each such translation unit's compile time; the header is
# compiled once (cmake/torch_pch.cpp) and force-included into the others.
function(vln_directory_targets dir out)
  get_property(targets DIRECTORY ${dir} PROPERTY BUILDSYSTEM_TARGETS)
  get_property(subdirs DIRECTORY ${dir} PROPERTY SUBDIRECTORIES)
  foreach(sub ${subdirs})
    vln_directory_targets(${sub} sub_targets)
    list(APPEND targets ${sub_targets})
  endforeach()
  set(${out} ${targets} PARENT_SCOPE)
endfunction()
if(VLN_WITH_TORCH AND VLN_PRECOMPILE_TORCH)
  # Two: libraries compile position-independent (-fPIC), executables as PIE (-fPIE), and a
  # precompiled header serves only the one it was compiled as.
  add_library(vln_torch_pch OBJECT cmake/torch_pch.cpp)
  add_executable(vln_torch_pch_exe cmake/torch_pch.cpp)
  foreach(pch vln_torch_pch vln_torch_pch_exe)
    target_link_libraries(${pch} PRIVATE ${TORCH_LIBRARIES} vln_warnings vln_sanitize)
    target_precompile_headers(${pch} PRIVATE <torch/torch.h>)
  endforeach()
  set(vln_torch_users vln::models vln::agents vln::train vln::decode vln::interop vln_models
    vln_agents vln_train vln_decode vln_interop ${TORCH_LIBRARIES})
  vln_directory_targets(${PROJECT_SOURCE_DIR} vln_all_targets)
  foreach(target ${vln_all_targets})
    get_target_property(type ${target} TYPE)
    if(target MATCHES "^vln_torch_pch" OR NOT type MATCHES "^(EXECUTABLE|STATIC_LIBRARY|SHARED_LIBRARY|MODULE_LIBRARY)$")
      continue()
    endif()
    get_target_property(libs ${target} LINK_LIBRARIES)
    foreach(lib ${libs})
      if(lib IN_LIST vln_torch_users)
        if(type STREQUAL "EXECUTABLE")
          target_precompile_headers(${target} REUSE_FROM vln_torch_pch_exe)
        else()
          target_precompile_headers(${target} REUSE_FROM vln_torch_pch)
        endif()
        break()
      endif()
    endforeach()
  endforeach()
endif()

# ---- Installable CMake package: find_package(vln) -------------------------------------------
include(CMakePackageConfigHelpers)
get_property(vln_modules GLOBAL PROPERTY VLN_MODULES)
install(TARGETS ${vln_modules} EXPORT vlnTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/vln DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT vlnTargets NAMESPACE vln:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/vln)
configure_package_config_file(cmake/vlnConfig.cmake.in ${PROJECT_BINARY_DIR}/vlnConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/vln)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/vlnConfigVersion.cmake
  COMPATIBILITY SameMajorVersion)
install(FILES ${PROJECT_BINARY_DIR}/vlnConfig.cmake ${PROJECT_BINARY_DIR}/vlnConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/vln)
