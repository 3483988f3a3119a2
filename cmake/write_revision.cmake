# Writes the commit the binaries are being built from into OUT (a header), at every build, and
# touches OUT only when that commit changes, so an unchanged commit recompiles nothing.
# "-dirty" marks a build of uncommitted changes to the code (src, include, CMake files).
# Called by the vln_revision target: cmake -DSOURCE_DIR=... -DOUT=... -P write_revision.cmake
set(revision "unknown")
find_package(Git QUIET)
if(GIT_FOUND)
  execute_process(COMMAND "${GIT_EXECUTABLE}" -C "${SOURCE_DIR}" rev-parse HEAD
                  OUTPUT_VARIABLE head RESULT_VARIABLE head_rc
                  OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  if(head_rc EQUAL 0 AND head)
    set(revision "${head}")
    execute_process(COMMAND "${GIT_EXECUTABLE}" -C "${SOURCE_DIR}" status --porcelain
                            --untracked-files=no -- src include cmake CMakeLists.txt
                    OUTPUT_VARIABLE changes OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
    if(changes)
      string(APPEND revision "-dirty")
    endif()
  endif()
endif()
set(content "// Generated at build time by cmake/write_revision.cmake.\n#pragma once\n#define VLN_BUILD_REVISION \"${revision}\"\n")
if(EXISTS "${OUT}")
  file(READ "${OUT}" previous)
endif()
if(NOT previous STREQUAL content)
  file(WRITE "${OUT}" "${content}")
endif()
