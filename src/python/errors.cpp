// vln's C++ errors as Python exceptions carrying the same message.
#include "bindings.hpp"
#include "vln/core/error.hpp"

namespace vln::python {

namespace {

// Owned by the module for the life of the process (exception types are never unloaded).
PyObject* data_error_type = nullptr;
PyObject* internal_error_type = nullptr;

void raise_data_error(const DataError& error) {
  py::object exc = py::reinterpret_borrow<py::object>(data_error_type)(error.what());
  exc.attr("file") = error.file();
  exc.attr("record") = error.record();
  exc.attr("field") = error.field();
  PyErr_SetObject(data_error_type, exc.ptr());
}

}  // namespace

void register_errors(py::module_& m) {
  // A DataError is bad input (ValueError) and, for MatterSim code that catches what the
  // original C++ simulator raises, a RuntimeError too.
  py::tuple bases = py::make_tuple(py::handle(PyExc_ValueError), py::handle(PyExc_RuntimeError));
  data_error_type = PyErr_NewExceptionWithDoc(
      "vln.DataError",
      "Bad input (a file, a record in it, a field, or an argument): the message says what was "
      "expected; .file, .record and .field name where.",
      bases.ptr(), nullptr);
  internal_error_type = PyErr_NewExceptionWithDoc(
      "vln.InternalError", "A broken invariant inside vln (a bug; please report it).",
      PyExc_RuntimeError, nullptr);
  if (data_error_type == nullptr || internal_error_type == nullptr) throw py::error_already_set();
  m.attr("DataError") = py::reinterpret_borrow<py::object>(data_error_type);
  m.attr("InternalError") = py::reinterpret_borrow<py::object>(internal_error_type);
  py::register_local_exception_translator([](std::exception_ptr error) {
    try {
      if (error) std::rethrow_exception(error);
    } catch (const DataError& e) {
      raise_data_error(e);
    } catch (const InternalError& e) {
      PyErr_SetString(internal_error_type, e.what());
    }
  });
}

}  // namespace vln::python
