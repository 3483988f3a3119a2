#include "bindings.hpp"

namespace vln::python {

py::object json_to_python(const nlohmann::ordered_json& value) {
  switch (value.type()) {
    case nlohmann::ordered_json::value_t::null: return py::none();
    case nlohmann::ordered_json::value_t::boolean: return py::bool_(value.get<bool>());
    case nlohmann::ordered_json::value_t::number_integer:
      return py::int_(value.get<std::int64_t>());
    case nlohmann::ordered_json::value_t::number_unsigned:
      return py::int_(value.get<std::uint64_t>());
    case nlohmann::ordered_json::value_t::number_float: return py::float_(value.get<double>());
    case nlohmann::ordered_json::value_t::string:
      return py::str(value.get_ref<const std::string&>());
    case nlohmann::ordered_json::value_t::array: {
      py::list list;
      for (const auto& item : value) list.append(json_to_python(item));
      return std::move(list);
    }
    case nlohmann::ordered_json::value_t::object: {
      py::dict dict;
      for (const auto& [key, item] : value.items()) dict[py::str(key)] = json_to_python(item);
      return std::move(dict);
    }
    default: return py::none();  // binary and discarded values never come from our JSON
  }
}

nlohmann::json python_to_json(const py::handle& value) {
  // json.dumps writes floats in shortest round-trip form, so nothing is lost on the way; NaN and
  // infinities are not JSON (ValueError).
  const std::string text = py::module_::import("json")
                               .attr("dumps")(value, py::arg("allow_nan") = false)
                               .cast<std::string>();
  return nlohmann::json::parse(text);
}

}  // namespace vln::python
