# study: comparisons as a product (vln_study) - a plan of arms x seeds x decodings expanded into
# cells, run as processes of the tools (vln_train, vln_eval), resumable, and reported with
# bootstrap intervals as tables and a self-contained HTML page. Never links LibTorch.
vln_add_module(study
  SOURCES plan.cpp study.cpp process.cpp runner.cpp report_data.cpp report.cpp
  PUBLIC_DEPS vln::recipe vln::eval vln::data vln::core
  PRIVATE_DEPS vln::viz vln::graph)
