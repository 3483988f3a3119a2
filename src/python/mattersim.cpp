// vln.mattersim (imported as MatterSim): Matterport3DSimulator's Python API over vln's
// simulator (rendering off), in both generations agents are written against (reference digest
// 1.7). The generation is chosen the way a MatterSim user meets it, by the start call:
//   init()        v0.1 (Speaker-Follower, EnvDrop): one agent per Simulator, scalar
//                 newEpisode(scanId, viewpointId, heading, elevation) and
//                 makeAction(index, heading, elevation), getState() -> one SimState
//   initialize()  v0.2 (MatterSim HEAD): setBatchSize(n), lists in newEpisode/makeAction
//                 (one entry per batch item), getState() -> a list of SimStates
// A call in the other generation's form raises TypeError saying which form this Simulator takes.
// Defaults are MatterSim's (320x240, vfov 0.8 rad, continuous angles, rendering ON); R2R code
// sets 640x480, 60 degrees, discretized, rendering off.
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "bindings.hpp"
#include "vln/core/error.hpp"
#include "vln/data/dataset.hpp"
#include "vln/graph/nav_graph.hpp"
#include "vln/sim/simulator.hpp"

namespace vln::python {

namespace {

// Graphs and navigable tables shared by every Simulator of the process with the same
// connectivity directory and camera settings: v0.1 agents make one simulator per batch item.
struct World {
  std::unique_ptr<graph::NavGraphSet> graphs;
  std::unique_ptr<sim::NavigableCache> cache;  // reads *graphs
};

std::string world_key(const std::string& dir, const sim::SimConfig& cfg) {
  return std::filesystem::weakly_canonical(dir).string() + "|" + std::to_string(cfg.width) + "x" +
         std::to_string(cfg.height) + "|" + std::to_string(cfg.vfov) + "|" +
         std::to_string(cfg.discretized) + "|" + std::to_string(cfg.min_elevation) + "|" +
         std::to_string(cfg.max_elevation);
}

// Called with the GIL held, which serialises access to the registry.
std::shared_ptr<const sim::NavigableCache> shared_world(const std::string& dir,
                                                        const sim::SimConfig& cfg) {
  static std::map<std::string, std::weak_ptr<World>> worlds;
  const std::string key = world_key(dir, cfg);
  std::shared_ptr<World> world = worlds[key].lock();
  if (!world) {
    world = std::make_shared<World>();
    world->graphs = std::make_unique<graph::NavGraphSet>(dir);
    world->cache = std::make_unique<sim::NavigableCache>(*world->graphs, cfg);
    worlds[key] = world;
  }
  return {world, world->cache.get()};  // aliasing: keeps the graphs alive with the cache
}

enum class Generation { kNotStarted, kV01, kV02 };

// A list-like argument (v0.2 form), as opposed to a scalar (v0.1 form).
bool is_list_like(const py::handle& value) {
  return py::isinstance<py::sequence>(value) && !py::isinstance<py::str>(value) &&
         !py::isinstance<py::bytes>(value);
}

// `value` as a T; a value of the wrong type raises TypeError naming the call and the argument.
template <class T>
T argument(const py::object& value, const char* call, const char* name, const char* expected) {
  try {
    return value.cast<T>();
  } catch (const py::cast_error&) {
    throw py::type_error(std::string(call) + ": argument '" + name + "': expected " + expected +
                         ", got " +
                         py::str(py::type::of(value).attr("__name__")).cast<std::string>());
  }
}

class MatterSimulator {
 public:
  MatterSimulator() {
    // MatterSim's defaults (reference digest 1.3).
    cfg_.width = 320;
    cfg_.height = 240;
    cfg_.vfov = 0.8;
    cfg_.discretized = false;
  }

  void setCameraResolution(int width, int height) {
    require_not_started("setCameraResolution");
    cfg_.width = width;
    cfg_.height = height;
  }
  void setCameraVFOV(double vfov) {
    require_not_started("setCameraVFOV");
    cfg_.vfov = vfov;
  }
  void setElevationLimits(double min_elevation, double max_elevation) {
    require_not_started("setElevationLimits");
    cfg_.min_elevation = min_elevation;
    cfg_.max_elevation = max_elevation;
  }
  void setDiscretizedViewingAngles(bool discretized) {
    require_not_started("setDiscretizedViewingAngles");
    cfg_.discretized = discretized;
  }
  void setRenderingEnabled(bool enabled) {
    require_not_started("setRenderingEnabled");
    rendering_ = enabled;
  }
  void setDepthEnabled(bool enabled) {
    require_not_started("setDepthEnabled");
    depth_ = enabled;
  }
  void setRestrictedNavigation(bool restricted) {
    require_not_started("setRestrictedNavigation");
    restricted_ = restricted;
  }
  void setPreloadingEnabled(bool preload) {
    require_not_started("setPreloadingEnabled");
    preload_ = preload;
  }
  void setBatchSize(int batch_size) {
    require_not_started("setBatchSize");
    if (batch_size < 1)
      throw DataError("setBatchSize", "", "batchSize",
                      "expected >= 1, got " + std::to_string(batch_size));
    batch_size_ = static_cast<std::size_t>(batch_size);
  }
  void setCacheSize(int /*size*/) { require_not_started("setCacheSize"); }  // textures only
  void setNavGraphPath(const std::string& path) {
    require_not_started("setNavGraphPath");
    nav_graph_path_ = path;
  }
  void setDatasetPath(const std::string& path) {
    require_not_started("setDatasetPath");
    dataset_path_ = path;
  }

  void init() {
    if (batch_size_ != 1)
      throw py::value_error(
          "init() is MatterSim v0.1's start call: one agent per Simulator, but setBatchSize(" +
          std::to_string(batch_size_) + ") was called; use initialize() for the v0.2 batched API");
    start(Generation::kV01);
  }
  void initialize() { start(Generation::kV02); }
  void close() {
    sim_.reset();
    generation_ = Generation::kNotStarted;
  }

  void newEpisode(const py::object& scan_id, const py::object& viewpoint_id,
                  const py::object& heading, const py::object& elevation) {
    const bool lists = is_list_like(scan_id);
    require_form("newEpisode", lists, "newEpisode(scanId, viewpointId, heading, elevation)",
                 "newEpisode([scanId, ...], [viewpointId, ...], [heading, ...], [elevation, ...])");
    constexpr const char* kCall = "newEpisode";
    if (lists)
      sim_->newEpisode(
          argument<std::vector<std::string>>(scan_id, kCall, "scanId", "a list of str"),
          argument<std::vector<std::string>>(viewpoint_id, kCall, "viewpointId", "a list of str"),
          argument<std::vector<double>>(heading, kCall, "heading", "a list of float"),
          argument<std::vector<double>>(elevation, kCall, "elevation", "a list of float"));
    else
      sim_->newEpisode(0, argument<std::string>(scan_id, kCall, "scanId", "str"),
                       argument<std::string>(viewpoint_id, kCall, "viewpointId", "str"),
                       argument<double>(heading, kCall, "heading", "float"),
                       argument<double>(elevation, kCall, "elevation", "float"));
  }

  void makeAction(const py::object& index, const py::object& heading, const py::object& elevation) {
    const bool lists = is_list_like(index);
    require_form("makeAction", lists, "makeAction(index, heading, elevation)",
                 "makeAction([index, ...], [heading, ...], [elevation, ...])");
    constexpr const char* kCall = "makeAction";
    if (lists)
      sim_->makeAction(
          argument<std::vector<int>>(index, kCall, "index", "a list of int"),
          argument<std::vector<double>>(heading, kCall, "heading", "a list of float"),
          argument<std::vector<double>>(elevation, kCall, "elevation", "a list of float"));
    else
      sim_->makeAction(0, argument<int>(index, kCall, "index", "int"),
                       argument<double>(heading, kCall, "heading", "float"),
                       argument<double>(elevation, kCall, "elevation", "float"));
  }

  // Copies: a state an agent keeps does not change under a later action, as in MatterSim.
  py::object getState() const {
    require_started("getState");
    if (generation_ == Generation::kV01) return py::cast(sim_->state(0));
    return py::cast(sim_->getState());
  }

 private:
  void require_not_started(const char* setter) const {
    if (generation_ != Generation::kNotStarted)
      throw std::runtime_error(std::string(setter) +
                               " must be called before init() / initialize(), as in MatterSim");
  }
  void require_started(const char* call) const {
    if (generation_ == Generation::kNotStarted)
      throw std::runtime_error(std::string(call) +
                               ": call init() (MatterSim v0.1 API) or initialize() (v0.2) first");
  }
  // The call form must be the started generation's (see the file comment).
  void require_form(const char* call, bool lists, const char* v01_form,
                    const char* v02_form) const {
    require_started(call);
    if (generation_ == Generation::kV01 && lists)
      throw py::type_error(std::string(call) +
                           ": this Simulator was started with init() (MatterSim v0.1 API), "
                           "which takes scalars: " +
                           v01_form +
                           "; start it with setBatchSize(n) and initialize() for the v0.2 "
                           "list form " +
                           v02_form);
    if (generation_ == Generation::kV02 && !lists)
      throw py::type_error(std::string(call) +
                           ": this Simulator was started with initialize() (MatterSim v0.2 "
                           "API), which takes lists, one entry per batch item: " +
                           v02_form + "; start it with init() for the v0.1 scalar form " +
                           v01_form);
  }

  std::string connectivity_dir() const {
    if (!nav_graph_path_.empty()) return nav_graph_path_;
    if (!dataset_path_.empty()) return data::Dataset(dataset_path_).connectivity_dir();
    return "connectivity";  // relative to the working directory, as vln_sim's default
  }

  void start(Generation generation) {
    if (generation_ != Generation::kNotStarted)
      throw std::runtime_error("init() / initialize() was already called on this Simulator");
    if (rendering_ || depth_)
      throw std::runtime_error(
          "MatterSim (vln): rendering is not available - this simulator has Matterport3D "
          "navigation graphs, not meshes or skyboxes. Call setRenderingEnabled(False)" +
          std::string(depth_ ? " and setDepthEnabled(False)" : "") +
          " before init() / initialize(), as the R2R agents do, and read the views as "
          "precomputed features (vln.FeatureStore over <dataset>/features/*.tsv)");
    if (!restricted_)
      throw std::runtime_error(
          "MatterSim (vln): setRestrictedNavigation(False) is not supported - navigableLocations "
          "are always limited to the camera's field of view (MatterSim v0.1 and the default of "
          "v0.2, which all R2R code uses)");
    cfg_.validate();
    auto cache = shared_world(connectivity_dir(), cfg_);
    if (preload_)
      for (const std::string& scan : cache->graphs().scans()) cache->scan(scan);
    sim_ = std::make_unique<sim::Simulator>(std::move(cache), batch_size_);
    generation_ = generation;
  }

  sim::SimConfig cfg_;
  std::string nav_graph_path_, dataset_path_;
  std::size_t batch_size_ = 1;
  bool rendering_ = true, depth_ = false, restricted_ = true, preload_ = false;
  Generation generation_ = Generation::kNotStarted;
  std::unique_ptr<sim::Simulator> sim_;
};

std::string viewpoint_repr(const sim::Viewpoint& v) {
  return "<ViewPoint " + v.viewpointId + " ix=" + std::to_string(v.ix) +
         " rel_heading=" + std::to_string(v.rel_heading) +
         " rel_elevation=" + std::to_string(v.rel_elevation) +
         " rel_distance=" + std::to_string(v.rel_distance) + ">";
}

void bind_states(py::module_& mm) {
  py::class_<sim::Viewpoint>(mm, "ViewPoint",
                             "A viewpoint of the navigation graph, relative to the camera")
      .def_readonly("viewpointId", &sim::Viewpoint::viewpointId)
      .def_readonly("ix", &sim::Viewpoint::ix, "index into the scan's connectivity records")
      .def_readonly("x", &sim::Viewpoint::x, "metres (float32 values, as MatterSim)")
      .def_readonly("y", &sim::Viewpoint::y)
      .def_readonly("z", &sim::Viewpoint::z)
      .def_property_readonly(
          "point", [](const sim::Viewpoint& v) { return py::make_tuple(v.x, v.y, v.z); },
          "(x, y, z): MatterSim v0.1's name for the position")
      .def_readonly("rel_heading", &sim::Viewpoint::rel_heading, "radians, right positive")
      .def_readonly("rel_elevation", &sim::Viewpoint::rel_elevation, "radians, up positive")
      .def_readonly("rel_distance", &sim::Viewpoint::rel_distance, "metres")
      .def("__repr__", &viewpoint_repr);
  py::class_<sim::SimState>(mm, "SimState", "The simulator's state for one agent")
      .def_readonly("scanId", &sim::SimState::scanId)
      .def_readonly("step", &sim::SimState::step, "actions since newEpisode")
      .def_readonly("viewIndex", &sim::SimState::viewIndex, "0..35 (discretized mode)")
      .def_readonly("heading", &sim::SimState::heading, "radians, [0, 2pi)")
      .def_readonly("elevation", &sim::SimState::elevation, "radians")
      .def_readonly("location", &sim::SimState::location)
      .def_readonly("navigableLocations", &sim::SimState::navigableLocations,
                    "[0] = location, then by angular distance from the view centre")
      .def_property_readonly(
          "rgb",
          [](const sim::SimState&) {
            return py::array_t<std::uint8_t>({0, 0, 3});
          },
          "empty: rendering is off")
      .def_property_readonly(
          "depth",
          [](const sim::SimState&) {
            return py::array_t<std::uint16_t>({0, 0, 1});
          },
          "empty: rendering is off")
      .def("__repr__", [](const sim::SimState& s) {
        return "<SimState " + s.scanId + " " + s.location.viewpointId +
               " step=" + std::to_string(s.step) + " viewIndex=" + std::to_string(s.viewIndex) +
               " navigable=" + std::to_string(s.navigableLocations.size()) + ">";
      });
}

}  // namespace

void bind_mattersim(py::module_& m) {
  py::module_ mm = m.def_submodule(
      "mattersim",
      "Matterport3DSimulator's Python API (rendering off) over vln's simulator; `import "
      "MatterSim` is this module. init() starts the v0.1 API (one agent, scalars), "
      "initialize() the v0.2 API (setBatchSize, lists).");
  bind_states(mm);
  using S = MatterSimulator;
  py::class_<S>(mm, "Simulator")
      .def(py::init<>())
      .def("setCameraResolution", &S::setCameraResolution, py::arg("width"), py::arg("height"))
      .def("setCameraVFOV", &S::setCameraVFOV, py::arg("vfov"), "radians")
      .def("setElevationLimits", &S::setElevationLimits, py::arg("min"), py::arg("max"))
      .def("setDiscretizedViewingAngles", &S::setDiscretizedViewingAngles, py::arg("value"))
      .def("setRenderingEnabled", &S::setRenderingEnabled, py::arg("value"),
           "only False is supported (init raises RuntimeError otherwise)")
      .def("setDepthEnabled", &S::setDepthEnabled, py::arg("value"))
      .def("setRestrictedNavigation", &S::setRestrictedNavigation, py::arg("value"))
      .def("setPreloadingEnabled", &S::setPreloadingEnabled, py::arg("value"),
           "load every scan of scans.txt and its navigable tables at init")
      .def("setBatchSize", &S::setBatchSize, py::arg("size"), "v0.2 (initialize) only")
      .def("setCacheSize", &S::setCacheSize, py::arg("size"), "accepted; textures only")
      .def("setNavGraphPath", &S::setNavGraphPath, py::arg("path"),
           "connectivity directory (scans.txt + <scan>_connectivity.json); default "
           "./connectivity")
      .def("setDatasetPath", &S::setDatasetPath, py::arg("path"),
           "a vln dataset directory: its connectivity/ is used unless setNavGraphPath is given")
      .def("init", &S::init, "start with MatterSim v0.1's API (scalar arguments)")
      .def("initialize", &S::initialize, "start with MatterSim v0.2's API (lists)")
      .def("close", &S::close)
      .def("newEpisode", &S::newEpisode, py::arg("scanId"), py::arg("viewpointId"),
           py::arg("heading"), py::arg("elevation"))
      .def("makeAction", &S::makeAction, py::arg("index"), py::arg("heading"), py::arg("elevation"))
      .def("getState", &S::getState);
}

}  // namespace vln::python
