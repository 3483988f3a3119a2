// vln.Panorama: EnvDrop's candidate lists (r2r_src/env.py make_candidate) through the engine of
// `vln_sim candidates` (sim/replay.hpp), so the two give the same lists.
#include <pybind11/stl.h>

#include <memory>
#include <string>

#include "bindings.hpp"
#include "vln/graph/nav_graph.hpp"
#include "vln/sim/panorama.hpp"
#include "vln/sim/replay.hpp"
#include "vln/sim/simulator.hpp"

namespace vln::python {

namespace {

// vln_sim candidates' set-up: the R2R camera (640x480, vfov 60, discretized), one sweep cached
// per viewpoint.
class Panorama {
 public:
  explicit Panorama(const std::string& connectivity)
      : graphs_(std::make_unique<graph::NavGraphSet>(connectivity)),
        panorama_(std::make_shared<sim::NavigableCache>(*graphs_, sim::SimConfig{})) {}

  // queries: [{"scanId", "viewpointId", "viewIndex"}, ...] -> the same list with "candidates".
  py::object candidate_lists(const py::handle& queries, const std::string& source) const {
    return json_to_python(sim::candidate_lists(panorama_, python_to_json(queries), source));
  }

  py::object candidates(const std::string& scan, const std::string& viewpoint,
                        int view_index) const {
    nlohmann::json query = nlohmann::json::array(
        {{{"scanId", scan}, {"viewpointId", viewpoint}, {"viewIndex", view_index}}});
    const auto lists = sim::candidate_lists(panorama_, query, "Panorama.candidates");
    return json_to_python(lists.at(0).at("candidates"));
  }

 private:
  std::unique_ptr<graph::NavGraphSet> graphs_;  // read by panorama_ (declared before it)
  sim::PanoramaCache panorama_;
};

}  // namespace

void bind_candidates(py::module_& m) {
  py::class_<Panorama>(m, "Panorama",
                       "EnvDrop's panoramic candidates (make_candidate) over a connectivity "
                       "directory, as `vln_sim candidates` computes them (640x480, vfov 60, "
                       "discretized; one sweep per viewpoint, cached)")
      .def(py::init<const std::string&>(), py::arg("connectivity"))
      .def("candidates", &Panorama::candidates, py::arg("scanId"), py::arg("viewpointId"),
           py::arg("viewIndex"),
           "[{'viewpointId', 'pointId', 'idx', 'heading', 'elevation', 'normalized_heading', "
           "'distance'}, ...] for an agent at the viewpoint looking at view viewIndex (0..35), "
           "in order of first discovery; STOP is not listed. Radians; heading relative to the "
           "view's heading (not wrapped), elevation and normalized_heading absolute, distance "
           "EnvDrop's angular offset in view pointId")
      .def("candidate_lists", &Panorama::candidate_lists, py::arg("queries"),
           py::arg("source") = "<queries>",
           "vln_sim candidates on a list of {'scanId', 'viewpointId', 'viewIndex'} dicts: the "
           "same list with 'candidates' added to each");
}

}  // namespace vln::python
