// vln.FeatureStore: a feature TSV (read through its binary cache, data/features.hpp) whose
// values numpy sees in place: every array is a read-only view of the store's one float block
// (the memory-mapped cache file once the cache exists), and holds a reference to the store so
// the memory outlives any `del store`.
#include "vln/data/features.hpp"

#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <string>
#include <vector>

#include "bindings.hpp"
#include "vln/core/error.hpp"
#include "vln/data/dataset.hpp"

namespace vln::python {

namespace {

using data::FeatureStore;

// A read-only float32 view of `rows` consecutive rows starting at `first`, owned by `owner`.
py::array rows_view(const py::object& owner, const float* first, std::vector<py::ssize_t> shape) {
  std::vector<py::ssize_t> strides(shape.size());
  py::ssize_t stride = sizeof(float);
  for (std::size_t k = shape.size(); k-- > 0;) {
    strides[k] = stride;
    stride *= shape[k];
  }
  py::array view(py::dtype::of<float>(), std::move(shape), std::move(strides), first, owner);
  view.attr("setflags")(py::arg("write") = false);
  return view;
}

const FeatureStore& store_of(const py::object& self) {
  return self.cast<const FeatureStore&>();
}

py::array all_rows(const py::object& self) {
  const FeatureStore& store = store_of(self);
  return rows_view(self, store.size() ? store.row(0) : nullptr,
                   {static_cast<py::ssize_t>(store.size()), FeatureStore::kViews, store.dim()});
}

py::object find_row(const py::object& self, const std::string& scan, const std::string& viewpoint) {
  const float* row = store_of(self).find(scan, viewpoint);
  if (row == nullptr) return py::none();
  return rows_view(self, row, {FeatureStore::kViews, store_of(self).dim()});
}

py::array row_at(const py::object& self, const py::tuple& key) {
  if (key.size() != 2) throw py::key_error("expected store[scanId, viewpointId]");
  const std::string scan = key[0].cast<std::string>(), viewpoint = key[1].cast<std::string>();
  py::object row = find_row(self, scan, viewpoint);
  if (row.is_none())
    throw py::key_error("no features for scan " + scan + ", viewpoint " + viewpoint + " in " +
                        store_of(self).source());
  return row;
}

FeatureStore open_dataset_features(const std::string& data_dir, const std::string& name) {
  return FeatureStore::read_tsv(data::Dataset(data_dir).feature_file(name));
}

}  // namespace

void bind_features(py::module_& m) {
  py::class_<FeatureStore>(m, "FeatureStore", py::buffer_protocol(),
                           "Per-view image features (36 views x dim float32 per viewpoint) of a "
                           "feature TSV, read through its checksummed binary cache. Arrays are "
                           "read-only views of the store's memory (no copy); each keeps the "
                           "store alive.")
      .def(py::init([](const std::string& tsv, bool use_cache) {
             return FeatureStore::read_tsv(tsv, use_cache);
           }),
           py::arg("tsv"), py::arg("use_cache") = true,
           "Read <name>.tsv (and use or refresh <name>.tsv.cache beside it)")
      .def_static("from_dataset", &open_dataset_features, py::arg("data"),
                  py::arg("name") = "synthetic",
                  "<data>/features/<name>.tsv of a dataset directory")
      .def_property_readonly("dim", &FeatureStore::dim, "feature size D")
      .def_property_readonly("source", &FeatureStore::source)
      .def_property_readonly("memory_mapped", &FeatureStore::memory_mapped,
                             "True when the values are the mapped cache file's pages (a read "
                             "through a matching cache, or a first read that wrote one), False "
                             "when they are on the heap (use_cache=False, or no cache could be "
                             "written)")
      .def_property_readonly("image_w", [](const FeatureStore& s) { return s.header.image_w; })
      .def_property_readonly("image_h", [](const FeatureStore& s) { return s.header.image_h; })
      .def_property_readonly(
          "vfov", [](const FeatureStore& s) { return s.header.vfov; }, "degrees, as in the TSV")
      .def("__len__", &FeatureStore::size)
      .def("keys", &FeatureStore::keys, "'<scanId>_<viewpointId>' per row, in row order")
      .def(
          "key",
          [](const FeatureStore& s, std::size_t row) {
            if (row >= s.size()) throw py::index_error("row " + std::to_string(row));
            return py::make_tuple(s.scan(row), s.viewpoint(row));
          },
          py::arg("row"), "(scanId, viewpointId) of a row")
      .def("__contains__",
           [](const FeatureStore& s, const py::tuple& key) {
             return key.size() == 2 &&
                    s.find(key[0].cast<std::string>(), key[1].cast<std::string>()) != nullptr;
           })
      .def("get", &find_row, py::arg("scanId"), py::arg("viewpointId"),
           "(36, dim) float32 view of a viewpoint's features (row = view index), or None")
      .def("__getitem__", &row_at, "store[scanId, viewpointId] -> (36, dim) view; KeyError")
      .def("array", &all_rows, "(rows, 36, dim) float32 view of every row, in row order")
      .def_buffer([](const FeatureStore& s) {
        // np.asarray(store) / memoryview(store): the same (rows, 36, dim) block, read-only.
        const auto dim = static_cast<py::ssize_t>(s.dim());
        return py::buffer_info(const_cast<float*>(s.size() ? s.row(0) : nullptr),
                               static_cast<py::ssize_t>(sizeof(float)),
                               py::format_descriptor<float>::format(), 3,
                               {static_cast<py::ssize_t>(s.size()),
                                static_cast<py::ssize_t>(FeatureStore::kViews), dim},
                               {static_cast<py::ssize_t>(FeatureStore::kViews * dim * 4), dim * 4,
                                static_cast<py::ssize_t>(4)},
                               /*readonly=*/true);
      });
}

}  // namespace vln::python
