# The torch.save reader on hand-written pickles (hostile and damaged ones included).
vln_add_test(test_torch_pickle LABEL unit SOURCES test_torch_pickle.cpp LIBS vln::interop)
# vln_import against state dicts that python3-torch writes with the reference parameter names.
# Runs with Debian's /usr/bin/python3 (where python3-torch installs); skipped (77) without torch.
if(TARGET vln_import AND TARGET vln_world_tool AND TARGET vln_eval_full)
  find_program(VLN_TORCH_PYTHON python3 PATHS /usr/bin NO_DEFAULT_PATH)
  if(VLN_TORCH_PYTHON)
    add_test(NAME python_reference_import
      COMMAND ${VLN_TORCH_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_reference_import.py
        ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
    set_tests_properties(python_reference_import PROPERTIES LABELS integration
      SKIP_RETURN_CODE 77 ENVIRONMENT "PYTHONDONTWRITEBYTECODE=1")
  endif()
endif()
