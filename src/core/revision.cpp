#include "vln/core/revision.hpp"

#include "vln_build_revision.h"

namespace vln {

std::string source_revision() {
  return VLN_BUILD_REVISION;
}

}  // namespace vln
