// The git revision of the checkout the libraries were built from, as runs and studies record it.
#pragma once

#include <string>

namespace vln {

/// The commit this library was built from, recorded at build time ("<sha>-dirty" when the code
/// had uncommitted changes; "unknown" outside a git checkout or without git). Fixed per binary,
/// so commits made while a study runs do not change what its cells record.
std::string source_revision();

}  // namespace vln
