#include "vln/viz/pictures.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <utility>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/graph/nav_graph.hpp"

namespace vln::viz {

namespace {

cv::Scalar scalar(Colour c) {
  return cv::Scalar(c.b, c.g, c.r);
}

const cv::Scalar kBlack(0, 0, 0);
const cv::Scalar kGraphEdge(215, 215, 215);
const cv::Scalar kGraphNode(150, 150, 150);
const cv::Scalar kSuccessRing(175, 225, 165);
const cv::Scalar kAxis(90, 90, 90);
const cv::Scalar kGrid(235, 235, 235);
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
constexpr double kFontScale = 0.45;
constexpr int kLineHeight = 18;

void write_png(const std::string& path, const cv::Mat& image) {
  write_png_bgr(path, image.data, image.cols, image.rows, image.step[0]);
}

// Cuts a caption line to what fits in `width` pixels.
std::string fit(const std::string& text, int width) {
  std::string out = text;
  int baseline = 0;
  while (!out.empty() && cv::getTextSize(out, kFont, kFontScale, 1, &baseline).width > width)
    out.pop_back();
  if (out.size() < text.size() && out.size() > 3) out.replace(out.size() - 3, 3, "...");
  return out;
}

// Breaks text at spaces into lines that fit in `width` pixels (a word longer than a line is cut).
std::vector<std::string> wrap(const std::string& text, int width) {
  std::vector<std::string> lines;
  std::string line, word;
  int baseline = 0;
  auto fits = [&](const std::string& t) {
    return cv::getTextSize(t, kFont, kFontScale, 1, &baseline).width <= width;
  };
  std::size_t at = 0;
  while (at <= text.size()) {
    std::size_t end = text.find(' ', at);
    if (end == std::string::npos) end = text.size();
    word = text.substr(at, end - at);
    at = end + 1;
    if (word.empty()) continue;
    std::string candidate = line.empty() ? word : line + " " + word;
    if (fits(candidate) || line.empty()) {
      line = candidate;
    } else {
      lines.push_back(line);
      line = word;
    }
  }
  if (!line.empty() || lines.empty()) lines.push_back(line);
  for (auto& l : lines) l = fit(l, width);
  return lines;
}

// Round tick spacing (1, 2 or 5 x 10^k) for about `target` intervals over `range`.
double tick_step(double range, int target) {
  if (!(range > 0)) return 1.0;
  double raw = range / target;
  double power = std::pow(10.0, std::floor(std::log10(raw)));
  double mantissa = raw / power;
  return (mantissa <= 1 ? 1 : mantissa <= 2 ? 2 : mantissa <= 5 ? 5 : 10) * power;
}

std::string tick_label(double value, double step) {
  char text[32];
  int decimals = step >= 1 ? 0 : static_cast<int>(std::ceil(-std::log10(step) - 1e-9));
  std::snprintf(text, sizeof text, "%.*f", decimals, std::abs(value) < step * 1e-6 ? 0.0 : value);
  return text;
}

void draw_chart(cv::Mat& canvas, const Chart& chart, int top, int width, int height) {
  const int left = 64, right = 24, title_h = 26, bottom = 40;
  const cv::Rect area(left, top + title_h, width - left - right, height - title_h - bottom);
  const std::string title =
      chart.y_label.empty() ? chart.title : chart.title + " (" + chart.y_label + ")";
  cv::putText(canvas, fit(title, width - 20), {10, top + 18}, kFont, 0.5, kBlack, 1, cv::LINE_AA);
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
  for (const auto& s : chart.series) {
    if (s.x.size() != s.y.size())
      throw DataError("", chart.title, s.label,
                      "series has " + std::to_string(s.x.size()) + " x values and " +
                          std::to_string(s.y.size()) + " y values");
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
      x0 = std::min(x0, s.x[i]), x1 = std::max(x1, s.x[i]);
      y0 = std::min(y0, s.y[i]), y1 = std::max(y1, s.y[i]);
    }
  }
  cv::rectangle(canvas, area, kAxis, 1);
  if (!std::isfinite(x0)) {
    cv::putText(canvas, "no data yet", {area.x + 10, area.y + 24}, kFont, kFontScale, kAxis, 1,
                cv::LINE_AA);
    return;
  }
  if (std::isfinite(chart.x_min)) x0 = chart.x_min;
  if (std::isfinite(chart.x_max)) x1 = chart.x_max;
  if (x1 <= x0) x0 -= 0.5, x1 = x0 + 1;
  if (y1 == y0) y0 -= 0.5, y1 += 0.5;
  const double x_step = tick_step(x1 - x0, 6), y_step = tick_step(y1 - y0, 5);
  // Axes start and end on ticks, so the ticks are round numbers.
  x0 = std::floor(x0 / x_step) * x_step, x1 = std::ceil(x1 / x_step) * x_step;
  y0 = std::floor(y0 / y_step) * y_step, y1 = std::ceil(y1 / y_step) * y_step;
  auto px = [&](double x) { return area.x + (x - x0) / (x1 - x0) * (area.width - 1); };
  auto py = [&](double y) {
    return area.y + area.height - 1 - (y - y0) / (y1 - y0) * (area.height - 1);
  };
  for (double x = x0; x <= x1 + x_step * 1e-6; x += x_step) {
    int u = static_cast<int>(std::lround(px(x)));
    cv::line(canvas, {u, area.y + 1}, {u, area.y + area.height - 2}, kGrid, 1);
    std::string label = tick_label(x, x_step);
    int baseline = 0;
    int w = cv::getTextSize(label, kFont, 0.4, 1, &baseline).width;
    cv::putText(canvas, label, {u - w / 2, area.y + area.height + 15}, kFont, 0.4, kAxis, 1,
                cv::LINE_AA);
  }
  for (double y = y0; y <= y1 + y_step * 1e-6; y += y_step) {
    int v = static_cast<int>(std::lround(py(y)));
    cv::line(canvas, {area.x + 1, v}, {area.x + area.width - 2, v}, kGrid, 1);
    std::string label = tick_label(y, y_step);
    int baseline = 0;
    int w = cv::getTextSize(label, kFont, 0.4, 1, &baseline).width;
    cv::putText(canvas, label, {area.x - w - 6, v + 4}, kFont, 0.4, kAxis, 1, cv::LINE_AA);
  }
  cv::rectangle(canvas, area, kAxis, 1);
  cv::putText(canvas, chart.x_label, {area.x + area.width / 2 - 30, area.y + area.height + 32},
              kFont, 0.4, kAxis, 1, cv::LINE_AA);
  int legend_y = area.y + 16;
  for (std::size_t k = 0; k < chart.series.size(); ++k) {
    const auto& s = chart.series[k];
    const cv::Scalar colour = scalar(series_colour(k));
    std::vector<cv::Point> run;
    auto flush = [&] {
      if (run.size() == 1) cv::circle(canvas, run[0], 2, colour, cv::FILLED, cv::LINE_AA);
      if (run.size() > 1) cv::polylines(canvas, run, false, colour, 2, cv::LINE_AA);
      run.clear();
    };
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) {
        flush();
        continue;
      }
      run.emplace_back(static_cast<int>(std::lround(px(s.x[i]))),
                       static_cast<int>(std::lround(py(s.y[i]))));
    }
    flush();
    if (s.x.size() <= 60)  // few points (validations): mark each
      for (std::size_t i = 0; i < s.x.size(); ++i)
        if (std::isfinite(s.x[i]) && std::isfinite(s.y[i]))
          cv::circle(canvas,
                     {static_cast<int>(std::lround(px(s.x[i]))),
                      static_cast<int>(std::lround(py(s.y[i])))},
                     3, colour, cv::FILLED, cv::LINE_AA);
    if (!s.label.empty()) {  // legend at the top left, where rising and falling curves rarely are
      const int x = area.x + 32;
      cv::line(canvas, {x - 22, legend_y - 4}, {x - 4, legend_y - 4}, colour, 2, cv::LINE_AA);
      cv::putText(canvas, s.label, {x, legend_y}, kFont, 0.4, kBlack, 1, cv::LINE_AA);
      legend_y += 16;
    }
  }
}

// The y range of a dot plot: every value, estimate, interval end and the reference line.
std::pair<double, double> dot_plot_range(const DotPlot& plot) {
  double y0 = std::numeric_limits<double>::infinity(), y1 = -y0;
  auto take = [&](double v) {
    if (std::isfinite(v)) y0 = std::min(y0, v), y1 = std::max(y1, v);
  };
  for (const auto& g : plot.groups) {
    for (double v : g.values) take(v);
    take(g.estimate), take(g.low), take(g.high);
  }
  take(plot.reference);
  return {y0, y1};
}

void draw_dot_plot(cv::Mat& canvas, const DotPlot& plot, int top, int width, int height) {
  const int left = 64, right = 24, title_h = 26, bottom = 36;
  const cv::Rect area(left, top + title_h, width - left - right, height - title_h - bottom);
  const std::string title =
      plot.y_label.empty() ? plot.title : plot.title + " (" + plot.y_label + ")";
  cv::putText(canvas, fit(title, width - 20), {10, top + 18}, kFont, 0.5, kBlack, 1, cv::LINE_AA);
  const auto range = dot_plot_range(plot);
  double y0 = range.first, y1 = range.second;
  if (!std::isfinite(y0) || plot.groups.empty()) {
    cv::rectangle(canvas, area, kAxis, 1);
    cv::putText(canvas, "no data yet", {area.x + 10, area.y + 24}, kFont, kFontScale, kAxis, 1,
                cv::LINE_AA);
    return;
  }
  if (y1 == y0) y0 -= 0.5, y1 += 0.5;
  const double step = tick_step(y1 - y0, 5);
  y0 = std::floor(y0 / step) * step, y1 = std::ceil(y1 / step) * step;
  auto py = [&](double y) {
    return static_cast<int>(
        std::lround(area.y + area.height - 1 - (y - y0) / (y1 - y0) * (area.height - 1)));
  };
  for (double y = y0; y <= y1 + step * 1e-6; y += step) {
    const int v = py(y);
    cv::line(canvas, {area.x + 1, v}, {area.x + area.width - 2, v}, kGrid, 1);
    const std::string label = tick_label(y, step);
    int baseline = 0;
    const int w = cv::getTextSize(label, kFont, 0.4, 1, &baseline).width;
    cv::putText(canvas, label, {area.x - w - 6, v + 4}, kFont, 0.4, kAxis, 1, cv::LINE_AA);
  }
  if (std::isfinite(plot.reference))
    cv::line(canvas, {area.x + 1, py(plot.reference)},
             {area.x + area.width - 2, py(plot.reference)}, kAxis, 1, cv::LINE_AA);
  cv::rectangle(canvas, area, kAxis, 1);
  const double slot = static_cast<double>(area.width) / static_cast<double>(plot.groups.size());
  for (std::size_t k = 0; k < plot.groups.size(); ++k) {
    const auto& g = plot.groups[k];
    const cv::Scalar colour = scalar(series_colour(k));
    const int centre =
        static_cast<int>(std::lround(area.x + slot * (static_cast<double>(k) + 0.5)));
    // The dots spread side by side left of the interval bar.
    const int n = static_cast<int>(g.values.size());
    for (int i = 0; i < n; ++i)
      if (std::isfinite(g.values[static_cast<std::size_t>(i)]))
        cv::circle(canvas,
                   {centre - 12 - 7 * (n - 1 - i), py(g.values[static_cast<std::size_t>(i)])}, 4,
                   colour, cv::FILLED, cv::LINE_AA);
    if (std::isfinite(g.low) && std::isfinite(g.high)) {
      const int x = centre + 6;
      cv::line(canvas, {x, py(g.low)}, {x, py(g.high)}, kBlack, 2, cv::LINE_AA);
      cv::line(canvas, {x - 5, py(g.low)}, {x + 5, py(g.low)}, kBlack, 2, cv::LINE_AA);
      cv::line(canvas, {x - 5, py(g.high)}, {x + 5, py(g.high)}, kBlack, 2, cv::LINE_AA);
    }
    if (std::isfinite(g.estimate))
      cv::line(canvas, {centre - 2, py(g.estimate)}, {centre + 14, py(g.estimate)}, colour, 3,
               cv::LINE_AA);
    const std::string label = fit(g.label, static_cast<int>(slot) - 6);
    int baseline = 0;
    const int w = cv::getTextSize(label, kFont, 0.4, 1, &baseline).width;
    cv::putText(canvas, label, {centre - w / 2, area.y + area.height + 16}, kFont, 0.4, kBlack, 1,
                cv::LINE_AA);
  }
}

}  // namespace

Colour series_colour(std::size_t i) {
  static const Colour palette[] = {{180, 100, 30}, {40, 130, 240}, {60, 160, 40},
                                   {40, 40, 200},  {160, 80, 150}, {120, 120, 120}};
  return palette[i % (sizeof palette / sizeof palette[0])];
}

void write_png_bgr(const std::string& path, const unsigned char* bgr, int width, int height,
                   std::size_t row_stride) {
  std::vector<unsigned char> bytes;
  try {
    const cv::Mat image(height, width, CV_8UC3, const_cast<unsigned char*>(bgr), row_stride);
    if (!cv::imencode(".png", image, bytes, {cv::IMWRITE_PNG_COMPRESSION, 6}))
      throw DataError(path, "", "", "PNG encoding failed");
  } catch (const cv::Exception& e) {
    throw DataError(path, "", "", std::string("PNG encoding failed: ") + e.what());
  }
  io::write_file_atomic(
      path, std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()));
}

void write_charts_png(const std::string& path, const std::vector<Chart>& charts, int width,
                      int panel_height) {
  if (charts.empty()) throw DataError(path, "", "", "no chart to draw");
  if (width < 200 || panel_height < 120)
    throw DataError(path, "", "", "a chart panel needs at least 200 x 120 pixels");
  cv::Mat canvas(panel_height * static_cast<int>(charts.size()), width, CV_8UC3,
                 cv::Scalar(255, 255, 255));
  for (std::size_t i = 0; i < charts.size(); ++i) {
    try {
      draw_chart(canvas, charts[i], static_cast<int>(i) * panel_height, width, panel_height);
    } catch (const DataError& e) {
      throw DataError(path, "chart " + std::to_string(i), "", e.what());
    }
  }
  write_png(path, canvas);
}

void write_dot_plots_png(const std::string& path, const std::vector<DotPlot>& plots, int width,
                         int panel_height) {
  if (plots.empty()) throw DataError(path, "", "", "no plot to draw");
  if (width < 200 || panel_height < 120)
    throw DataError(path, "", "", "a plot panel needs at least 200 x 120 pixels");
  cv::Mat canvas(panel_height * static_cast<int>(plots.size()), width, CV_8UC3,
                 cv::Scalar(255, 255, 255));
  for (std::size_t i = 0; i < plots.size(); ++i)
    draw_dot_plot(canvas, plots[i], static_cast<int>(i) * panel_height, width, panel_height);
  write_png(path, canvas);
}

void write_trajectory_png(const std::string& path, const graph::ScanGraph& graph,
                          const data::Episode& episode,
                          const std::vector<data::TrajectoryPoint>& trajectory,
                          const std::vector<std::string>& caption, const TrajectoryStyle& style) {
  auto lookup = [&](const std::string& id, const std::string& field) {
    auto ix = graph.index(id);
    if (!ix)
      throw DataError(path, "episode " + episode.instr_id, field,
                      "viewpoint '" + id + "' is not in scan " + graph.scan_id());
    return static_cast<std::uint32_t>(*ix);
  };
  if (episode.path.empty()) throw DataError(path, "episode " + episode.instr_id, "path", "empty");
  std::vector<std::uint32_t> route, walked;
  for (const auto& v : episode.path) route.push_back(lookup(v, "path"));
  for (const auto& p : trajectory) {
    auto ix = lookup(p.viewpoint, "trajectory");
    if (walked.empty() || walked.back() != ix) walked.push_back(ix);  // turns in place: one point
  }
  double z_low = std::numeric_limits<double>::infinity(), z_high = -z_low;
  for (auto ix : route)
    z_low = std::min(z_low, graph.position(ix).z), z_high = std::max(z_high, graph.position(ix).z);
  for (auto ix : walked)
    z_low = std::min(z_low, graph.position(ix).z), z_high = std::max(z_high, graph.position(ix).z);
  std::vector<char> shown(graph.size(), 0);
  for (std::size_t i = 0; i < graph.size(); ++i) {
    double z = graph.position(i).z;
    shown[i] =
        graph.included(i) && z >= z_low - style.floor_band_m && z <= z_high + style.floor_band_m;
  }
  for (auto ix : route) shown[ix] = 1;
  for (auto ix : walked) shown[ix] = 1;

  // Bounds: every shown viewpoint and the goal's success circle.
  const auto& goal = graph.position(route.back());
  double x0 = goal.x - data::kSuccessDistance, x1 = goal.x + data::kSuccessDistance;
  double y0 = goal.y - data::kSuccessDistance, y1 = goal.y + data::kSuccessDistance;
  for (std::size_t i = 0; i < graph.size(); ++i) {
    if (!shown[i]) continue;
    const auto& p = graph.position(i);
    x0 = std::min(x0, p.x), x1 = std::max(x1, p.x), y0 = std::min(y0, p.y), y1 = std::max(y1, p.y);
  }
  x0 -= style.margin_m, x1 += style.margin_m, y0 -= style.margin_m, y1 += style.margin_m;
  const int width = std::max(200, style.width_px);
  std::vector<std::string> lines;
  for (const auto& text : caption)
    for (auto& line : wrap(text, width - 16)) lines.push_back(std::move(line));
  const int caption_h = kLineHeight * static_cast<int>(lines.size() + 1) + 6;
  const double scale = width / (x1 - x0);
  const int map_h = static_cast<int>(std::ceil((y1 - y0) * scale));
  cv::Mat canvas(caption_h + map_h, width, CV_8UC3, cv::Scalar(255, 255, 255));
  auto at = [&](std::uint32_t ix) {
    const auto& p = graph.position(ix);
    return cv::Point2d((p.x - x0) * scale, caption_h + (y1 - p.y) * scale);
  };
  // Sub-pixel drawing: OpenCV takes fixed-point coordinates with `shift` fractional bits.
  constexpr int kShift = 4;
  constexpr double kOne = 1 << kShift;  // one pixel in fixed point
  auto fixed = [](cv::Point2d p) {
    return cv::Point(static_cast<int>(std::lround(p.x * kOne)),
                     static_cast<int>(std::lround(p.y * kOne)));
  };
  for (std::size_t i = 0; i < graph.size(); ++i) {
    if (!shown[i]) continue;
    for (auto j : graph.neighbors(i))
      if (j > i && shown[j])
        cv::line(canvas, fixed(at(static_cast<std::uint32_t>(i))), fixed(at(j)), kGraphEdge, 1,
                 cv::LINE_AA, kShift);
  }
  for (std::size_t i = 0; i < graph.size(); ++i)
    if (shown[i])
      cv::circle(canvas, fixed(at(static_cast<std::uint32_t>(i))), static_cast<int>(2 * kOne),
                 kGraphNode, cv::FILLED, cv::LINE_AA, kShift);
  cv::circle(canvas, fixed(at(route.back())),
             static_cast<int>(std::lround(data::kSuccessDistance * scale * kOne)), kSuccessRing, 1,
             cv::LINE_AA, kShift);
  auto polyline = [&](const std::vector<std::uint32_t>& points, cv::Scalar colour, int thickness) {
    for (std::size_t k = 1; k < points.size(); ++k)
      cv::line(canvas, fixed(at(points[k - 1])), fixed(at(points[k])), colour, thickness,
               cv::LINE_AA, kShift);
  };
  polyline(route, scalar(kReferenceColour), 5);
  polyline(walked, scalar(kTrajectoryColour), 2);
  for (auto ix : walked)
    cv::circle(canvas, fixed(at(ix)), static_cast<int>(3 * kOne), scalar(kTrajectoryColour),
               cv::FILLED, cv::LINE_AA, kShift);
  const cv::Point2d goal_px = at(route.back());
  cv::rectangle(canvas, fixed(goal_px - cv::Point2d(6, 6)), fixed(goal_px + cv::Point2d(6, 6)),
                scalar(kReferenceColour), cv::FILLED, cv::LINE_AA, kShift);
  cv::circle(canvas, fixed(at(route.front())), static_cast<int>(7 * kOne), scalar(kStartColour),
             cv::FILLED, cv::LINE_AA, kShift);
  const cv::Point2d end = at(walked.back());
  cv::line(canvas, fixed(end - cv::Point2d(7, 7)), fixed(end + cv::Point2d(7, 7)),
           scalar(kTrajectoryColour), 3, cv::LINE_AA, kShift);
  cv::line(canvas, fixed(end + cv::Point2d(-7, 7)), fixed(end + cv::Point2d(7, -7)),
           scalar(kTrajectoryColour), 3, cv::LINE_AA, kShift);

  int y = kLineHeight;
  for (const auto& line : lines) {
    cv::putText(canvas, line, {8, y}, kFont, kFontScale, kBlack, 1, cv::LINE_AA);
    y += kLineHeight;
  }
  cv::putText(canvas,
              fit("green: reference path to the goal (square, 3 m ring); red: the agent (x = its "
                  "stop); blue: start",
                  width - 16),
              {8, y}, kFont, 0.4, kAxis, 1, cv::LINE_AA);
  write_png(path, canvas);
}

}  // namespace vln::viz
