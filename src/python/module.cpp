// The `vln` Python extension: the simulator (vln.mattersim, re-exported by MatterSim.py), the
// evaluator, the feature store and the panoramic candidate lists over the C++ libraries. No
// LibTorch: agents in Python bring their own.
#include "bindings.hpp"

PYBIND11_MODULE(vln, m) {
  m.doc() =
      "vln: the vision-and-language navigation toolkit from Python - score results files as "
      "vln_eval does (score_results), read precomputed view features without copying "
      "(FeatureStore), EnvDrop's panoramic candidates (Panorama) and a MatterSim-compatible "
      "simulator (vln.mattersim, also importable as MatterSim).";
  m.attr("__version__") = VLN_VERSION;
  vln::python::register_errors(m);
  vln::python::bind_mattersim(m);
  vln::python::bind_scoring(m);
  vln::python::bind_features(m);
  vln::python::bind_candidates(m);
}
