// geom is mostly inline; this unit anchors the library target.
#include "vln/geom/angles.hpp"

namespace vln::geom {
static_assert(view_index(11, 2) == 35, "36 views");
}  // namespace vln::geom
