// The pieces of the `vln` extension module (src/python/module.cpp puts them together).
#pragma once

#include <pybind11/pybind11.h>

#include <nlohmann/json.hpp>

namespace vln::python {

namespace py = pybind11;

/// vln.DataError (a ValueError and a RuntimeError, with .file/.record/.field) and
/// vln.InternalError (RuntimeError), and the translator that raises them for vln's C++ errors.
void register_errors(py::module_& m);

/// vln.mattersim: Simulator, SimState, ViewPoint (MatterSim v0.1 and v0.2 APIs).
void bind_mattersim(py::module_& m);
/// vln.score_results: vln_eval --json as a dict.
void bind_scoring(py::module_& m);
/// vln.FeatureStore: the feature TSV (through its binary cache) as zero-copy numpy arrays.
void bind_features(py::module_& m);
/// vln.Panorama: EnvDrop's candidate lists as `vln_sim candidates` gives them.
void bind_candidates(py::module_& m);

/// JSON values as Python objects (dict, list, str, int, float, bool, None); object keys keep
/// their order.
py::object json_to_python(const nlohmann::ordered_json& value);
/// A Python object through the json module (json.dumps), as a JSON value.
nlohmann::json python_to_json(const py::handle& value);

}  // namespace vln::python
