// Preview pictures (private to the world module; OpenCV stays out of public headers).
#pragma once

#include <string>

#include "vln/world/house.hpp"
#include "vln/world/navigation.hpp"
#include "vln/world/render.hpp"

namespace vln::world {

/// Top-down map: rooms coloured by type, walls, objects in their colours, graph edges and nodes
/// (doorway viewpoints drawn as squares). +y points up in the picture.
void write_map_png(const std::string& path, const House& house, const NavGraph& graph,
                   double pixels_per_metre);
/// Writes an RGB image (ViewImage::rgb) as PNG.
void write_rgb_png(const std::string& path, const ViewImage& image);

}  // namespace vln::world
