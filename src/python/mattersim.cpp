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

#include <climits>
#include <cmath>
#include <filesystem>
#include <map>
#include <memory>
#include <random>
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

// A 0-d numpy array is a scalar to MatterSim's binding (it converts through __index__ /
// __float__), though it also passes as a sequence.
bool is_zero_dim_array(const py::handle& value) {
  return py::hasattr(value, "ndim") && py::hasattr(value, "shape") &&
         py::int_(value.attr("ndim")).cast<long>() == 0;
}

// A list-like argument (v0.2 form), as opposed to a scalar (v0.1 form).
bool is_list_like(const py::handle& value) {
  return py::isinstance<py::sequence>(value) && !py::isinstance<py::str>(value) &&
         !py::isinstance<py::bytes>(value) && !is_zero_dim_array(value);
}

std::string type_name(const py::handle& value) {
  return py::str(py::type::of(value).attr("__name__")).cast<std::string>();
}

// An integer argument as MatterSim's binding converts it to a C int (anything with __index__:
// int, bool, numpy integers and 0-d integer arrays; never a float); TypeError otherwise, as the
// binding raises, naming the call, the argument and, for a value that does not fit, the range.
long long integer_argument(const py::handle& value, const char* call, const std::string& name) {
  constexpr long long low = INT_MIN, high = INT_MAX;
  if (PyFloat_Check(value.ptr()) || !PyIndex_Check(value.ptr()))
    throw py::type_error(std::string(call) + ": argument '" + name + "': expected int, got " +
                         type_name(value));
  const py::int_ index = py::reinterpret_steal<py::int_>(PyNumber_Index(value.ptr()));
  if (!index) {  // e.g. a 0-d float array, whose __index__ refuses
    PyErr_Clear();
    throw py::type_error(std::string(call) + ": argument '" + name + "': expected int, got " +
                         type_name(value));
  }
  int overflow = 0;
  const long long v = PyLong_AsLongLongAndOverflow(index.ptr(), &overflow);
  if (overflow != 0 || v < low || v > high)
    throw py::type_error(std::string(call) + ": argument '" + name +
                         "': " + py::repr(index).cast<std::string>() +
                         " is out of range (expected an int " + "from " + std::to_string(low) +
                         " to " + std::to_string(high) + ")");
  return v;
}

std::vector<int> integer_list(const py::object& values, const char* call, const char* name) {
  std::vector<int> out;
  std::size_t i = 0;
  for (const auto& v : values)
    out.push_back(static_cast<int>(
        integer_argument(v, call, std::string(name) + "[" + std::to_string(i++) + "]")));
  return out;
}

// A setter's value that the simulator cannot use, refused when it is set (not at init()).
void require_config(bool ok, const char* setter, const std::string& problem) {
  if (!ok) throw DataError(setter, "", "value", problem);
}

// MatterSim's NavGraph generator: one per process (a magic static), seeded by the first
// simulator that reaches it with that simulator's setSeed value (default 1).
std::default_random_engine& viewpoint_generator(int seed) {
  static std::default_random_engine generator(
      static_cast<std::default_random_engine::result_type>(seed));
  return generator;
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

  void setCameraResolution(const py::object& width, const py::object& height) {
    require_not_started("setCameraResolution");
    constexpr const char* kCall = "setCameraResolution";
    const auto w = integer_argument(width, kCall, "width"),
               h = integer_argument(height, kCall, "height");
    require_config(w > 0 && h > 0, kCall,
                   "expected a width and a height > 0 pixels, got " + std::to_string(w) + " x " +
                       std::to_string(h));
    cfg_.width = static_cast<int>(w);
    cfg_.height = static_cast<int>(h);
  }
  void setCameraVFOV(double vfov) {
    require_not_started("setCameraVFOV");
    require_config(
        vfov > 0.0 && vfov < M_PI, "setCameraVFOV",
        "expected radians in (0, pi), got " + py::repr(py::float_(vfov)).cast<std::string>());
    cfg_.vfov = vfov;
  }
  // MatterSim's own contract: false (limits unchanged) for a min outside (-pi/2, 0) or a max
  // outside (0, pi/2).
  bool setElevationLimits(double min_elevation, double max_elevation) {
    require_not_started("setElevationLimits");
    if (!(min_elevation < 0.0 && min_elevation > -M_PI / 2 && max_elevation > 0.0 &&
          max_elevation < M_PI / 2))
      return false;
    cfg_.min_elevation = min_elevation;
    cfg_.max_elevation = max_elevation;
    return true;
  }
  void setSeed(const py::object& seed) {
    require_not_started("setSeed");
    seed_ = static_cast<int>(integer_argument(seed, "setSeed", "seed"));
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
  /// At most kMaxBatch agents: each holds a state, so a batch of 2^40 cannot be allocated.
  static constexpr long long kMaxBatch = 1 << 20;
  void setBatchSize(const py::object& batch_size) {
    require_not_started("setBatchSize");
    const auto size = integer_argument(batch_size, "setBatchSize", "size");
    if (size < 1 || size > kMaxBatch)
      throw DataError(
          "setBatchSize", "", "batchSize",
          "expected 1 to " + std::to_string(kMaxBatch) + " agents, got " + std::to_string(size));
    batch_size_ = static_cast<std::size_t>(size);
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
    viewpoint_generator(seed_);  // MatterSim's NavGraph (and its generator) exists from here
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
          integer_list(index, kCall, "index"),
          argument<std::vector<double>>(heading, kCall, "heading", "a list of float"),
          argument<std::vector<double>>(elevation, kCall, "elevation", "a list of float"));
    else
      sim_->makeAction(0, static_cast<int>(integer_argument(index, kCall, "index")),
                       argument<double>(heading, kCall, "heading", "float"),
                       argument<double>(elevation, kCall, "elevation", "float"));
  }

  // MatterSim HEAD: per scan a random included viewpoint (the process's NavGraph generator:
  // uniform over the scan's records, then on to the next included one) and a random heading in
  // [0, 2 pi) from a generator created afresh for the call; elevation 0. v0.2 form only.
  void newRandomEpisode(const py::object& scan_ids) {
    require_started("newRandomEpisode");
    if (generation_ != Generation::kV02 || !is_list_like(scan_ids))
      throw py::type_error(
          "newRandomEpisode([scanId, ...]): MatterSim v0.2's call (setBatchSize(n), "
          "initialize()), one scan per batch item; MatterSim v0.1 has no newRandomEpisode");
    const auto scans =
        argument<std::vector<std::string>>(scan_ids, "newRandomEpisode", "scanId", "a list of str");
    auto& viewpoints = viewpoint_generator(seed_);
    std::default_random_engine headings;
    std::uniform_real_distribution<double> heading(0.0, M_PI * 2.0);
    std::vector<std::string> ids;
    std::vector<double> heading_values;
    for (const auto& scan : scans) {
      ids.push_back(random_viewpoint(scan, viewpoints));
      heading_values.push_back(heading(headings));
    }
    sim_->newEpisode(scans, ids, heading_values, std::vector<double>(scans.size(), 0.0));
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

  const std::string& random_viewpoint(const std::string& scan,
                                      std::default_random_engine& generator) {
    const auto& graph = sim_->cache().graphs().scan(scan);
    std::uniform_int_distribution<int> start(0, static_cast<int>(graph.size()) - 1);
    const auto first = static_cast<std::size_t>(start(generator));
    for (std::size_t ix = first;;) {
      if (graph.included(ix)) return graph.id(ix);
      if (++ix >= graph.size()) ix = 0;
      if (ix == first)
        throw DataError(graph.source(), "", "included",
                        "scan " + scan + " has no included viewpoint");
    }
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
  int seed_ = 1;  // MatterSim's randomSeed default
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
      .def("setSeed", &S::setSeed, py::arg("seed"),
           "newRandomEpisode's viewpoint generator seed (default 1; MatterSim: the process's first "
           "simulator seeds it)")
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
      .def("newRandomEpisode", &S::newRandomEpisode, py::arg("scanId"),
           "v0.2: a random included viewpoint and heading per scan, elevation 0")
      .def("getState", &S::getState);
}

}  // namespace vln::python
