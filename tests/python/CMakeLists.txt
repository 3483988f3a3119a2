# Python tests: python3 (the one the modules are built for) with PYTHONPATH at <build>/python,
# checked against the CLIs' own outputs on the tiny fixtures. Exit code 77 = skipped.
function(vln_add_python_test name label script)
  add_test(NAME ${name} COMMAND ${VLN_PYTHON_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/${script}
    ${ARGN})
  set_tests_properties(${name} PROPERTIES LABELS ${label} SKIP_RETURN_CODE 77
    ENVIRONMENT "PYTHONPATH=${VLN_PYTHON_DIR};PYTHONDONTWRITEBYTECODE=1")
endfunction()

set(fixtures ${PROJECT_SOURCE_DIR}/tests/fixtures)
vln_add_python_test(python_mattersim_errors integration test_mattersim_errors.py
  ${fixtures}/graph ${fixtures}/eval/world)
vln_add_python_test(python_features integration test_features.py
  ${fixtures}/data/features_tiny.tsv)
vln_add_python_test(python_readme_example integration test_readme_example.py
  ${PROJECT_SOURCE_DIR}/README.md ${fixtures}/eval/world)
if(TARGET vln_sim_cli)
  vln_add_python_test(python_mattersim_parity integration test_mattersim_parity.py
    $<TARGET_FILE:vln_sim_cli> ${fixtures}/graph ${fixtures}/eval/world/connectivity)
  # The real Matterport3D graphs: every scan, shortest paths from one start to 5 goals (~12 s;
  # on these, x ** 2 != x * x for some angles, which EnvDrop's candidate distance follows).
  vln_add_python_test(python_mattersim_parity_r2r r2r test_mattersim_parity.py --starts 1
    --goals 5 $<TARGET_FILE:vln_sim_cli> ${VLN_SHARED_DATA}/connectivity)
endif()
if(TARGET vln_eval_tool)
  vln_add_python_test(python_scoring integration test_scoring.py $<TARGET_FILE:vln_eval_tool>
    ${fixtures}/eval/world ${fixtures}/eval/results_hand.json)
endif()
vln_add_python_test(python_setup_pth integration test_setup_pth.py
  ${PROJECT_SOURCE_DIR}/scripts/setup.sh ${PROJECT_BINARY_DIR})
