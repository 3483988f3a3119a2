// The git revision of the checkout the libraries were built from, as runs and studies record it.
#pragma once

#include <string>

namespace vln {

/// HEAD of the source checkout this library was built from, read when called ("unknown"
/// outside a git checkout or without git).
std::string source_revision();

}  // namespace vln
