// Pictures of results: an episode's trajectory drawn over its scan's navigation graph, and line
// charts (training curves). PNG files via OpenCV, which stays out of this header.
#pragma once

#include <limits>
#include <string>
#include <vector>

#include "vln/data/episode.hpp"
#include "vln/data/trajectory.hpp"

namespace vln::graph {
class ScanGraph;
}

namespace vln::viz {

struct TrajectoryStyle {
  int width_px = 720;     ///< picture width; the height follows the drawn area's aspect
  double margin_m = 1.5;  ///< world margin around the drawn viewpoints
  /// Viewpoints more than this far below or above the episode's path and trajectory are left
  /// out (other floors of a Matterport3D house would lie on top of this one).
  double floor_band_m = 1.5;
};

/// Top-down picture (+y up, +x right) of one episode: the scan's viewpoints (grey dots) and
/// edges (light grey) near the episode's floor, the 3 m success circle around the goal, the
/// reference path (green), the trajectory (red, its viewpoints as red dots, the final one
/// as a cross), the start (blue disc) and the goal (green square), and `caption` at the top
/// (each entry wrapped at spaces to the picture's width). Viewpoints that `graph` does not
/// know -> DataError naming the episode; an unwritable path -> DataError naming it.
void write_trajectory_png(const std::string& path, const graph::ScanGraph& graph,
                          const data::Episode& episode,
                          const std::vector<data::TrajectoryPoint>& trajectory,
                          const std::vector<std::string>& caption,
                          const TrajectoryStyle& style = {});

struct Series {
  std::string label;
  std::vector<double> x, y;  ///< same length; non-finite points are skipped
};

struct Chart {
  std::string title, x_label, y_label;  ///< the y label is shown after the title
  std::vector<Series> series;           ///< drawn in a fixed colour order, with a legend
  /// The x axis range; NaN = from the data. Stacked panels of one run share it this way.
  double x_min = std::numeric_limits<double>::quiet_NaN();
  double x_max = std::numeric_limits<double>::quiet_NaN();
};

/// The charts stacked top to bottom in one PNG, each panel `width` x `panel_height` pixels,
/// with axes ticked at round numbers. x and y of a series of different lengths -> DataError
/// naming the series; no chart -> DataError; an unwritable path -> DataError naming it.
void write_charts_png(const std::string& path, const std::vector<Chart>& charts, int width = 800,
                      int panel_height = 300);

/// A group of a dot plot: one dot per value (a seed's result), and an estimate with its interval
/// (a bar with caps and a tick), NaN where there is none.
struct DotGroup {
  std::string label;
  std::vector<double> values;
  double estimate = std::numeric_limits<double>::quiet_NaN();
  double low = std::numeric_limits<double>::quiet_NaN();
  double high = std::numeric_limits<double>::quiet_NaN();
};

struct DotPlot {
  std::string title, y_label;
  std::vector<DotGroup> groups;  ///< left to right, coloured in the series order
  /// A horizontal reference line (e.g. 0 for differences); NaN = none.
  double reference = std::numeric_limits<double>::quiet_NaN();
};

/// The plots stacked top to bottom in one PNG, each `width` x `panel_height` pixels: per group its
/// dots side by side, its interval and estimate, its label below. No plot -> DataError; an
/// unwritable path -> DataError naming it.
void write_dot_plots_png(const std::string& path, const std::vector<DotPlot>& plots,
                         int width = 800, int panel_height = 260);

/// Writes 8-bit BGR pixels (`row_stride` bytes per row) as PNG at a fixed compression level, so
/// identical pixels give identical files; atomically. Failure -> DataError naming `path`.
void write_png_bgr(const std::string& path, const unsigned char* bgr, int width, int height,
                   std::size_t row_stride);

/// The pixel colours the pictures use (BGR, as OpenCV stores them), for tests and legends.
struct Colour {
  unsigned char b, g, r;
};
constexpr Colour kReferenceColour{60, 160, 40};
constexpr Colour kTrajectoryColour{40, 40, 220};
constexpr Colour kStartColour{200, 110, 30};
/// Colour of the i-th series of a chart.
Colour series_colour(std::size_t i);

}  // namespace vln::viz
