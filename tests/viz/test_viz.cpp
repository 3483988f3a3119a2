// Pictures: where the trajectory picture puts the route, the trajectory and the start (pixel
// colours at computed positions), chart panel sizes and series colours, byte-identical output,
// and bad input.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/graph/nav_graph.hpp"
#include "vln/viz/pictures.hpp"

namespace {

using vln::viz::Colour;

std::string temp_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("vln_viz_" + std::to_string(::getpid()) + "_" + name))
      .string();
}

vln::graph::Panorama panorama(const std::string& id, double x, double y,
                              std::vector<bool> unobstructed) {
  vln::graph::Panorama p;
  p.image_id = id;
  p.pose = {1, 0, 0, x, 0, 1, 0, y, 0, 0, 1, 1.5, 0, 0, 0, 1};
  p.visible = unobstructed;
  p.unobstructed = std::move(unobstructed);
  return p;
}

// a(0,0) - b(2,0) - c(4,0) - d(6,0) on a line, e(2,3) above b.
vln::graph::ScanGraph line_graph() {
  std::vector<vln::graph::Panorama> p;
  p.push_back(panorama("a", 0, 0, {false, true, false, false, false}));
  p.push_back(panorama("b", 2, 0, {true, false, true, false, true}));
  p.push_back(panorama("c", 4, 0, {false, true, false, true, false}));
  p.push_back(panorama("d", 6, 0, {false, false, true, false, false}));
  p.push_back(panorama("e", 2, 3, {false, true, false, false, false}));
  return vln::graph::ScanGraph("scan", std::move(p));
}

bool is(const cv::Vec3b& pixel, Colour c) {
  return pixel[0] == c.b && pixel[1] == c.g && pixel[2] == c.r;
}

// Whether any pixel within `radius` of (u, v) has colour c.
bool near(const cv::Mat& image, double u, double v, Colour c, int radius = 1) {
  for (int dv = -radius; dv <= radius; ++dv)
    for (int du = -radius; du <= radius; ++du)
      if (is(image.at<cv::Vec3b>(static_cast<int>(std::lround(v)) + dv,
                                 static_cast<int>(std::lround(u)) + du),
             c))
        return true;
  return false;
}

TEST(Viz, TrajectoryPictureDrawsRouteTrajectoryAndStartWhereTheyAre) {
  auto graph = line_graph();
  vln::data::Episode episode;
  episode.instr_id = "7_0";
  episode.scan = "scan";
  episode.path = {"a", "b", "c"};
  std::vector<vln::data::TrajectoryPoint> walked = {
      {"a", 0, 0}, {"b", 0, 0}, {"b", 1, 0}, {"e", 0, 0}};
  vln::viz::TrajectoryStyle style;
  style.width_px = 400;
  const std::vector<std::string> caption = {"7_0  NE 4.00 m", "walk to c"};
  const auto path = temp_path("trajectory.png");
  vln::viz::write_trajectory_png(path, graph, episode, walked, caption, style);
  cv::Mat image = cv::imread(path, cv::IMREAD_COLOR);
  ASSERT_FALSE(image.empty());
  // Drawn area: x from min(0, goal 4 - 3) - 1.5 to max(6, 4 + 3) + 1.5 = [-1.5, 8.5] (10 m in
  // 400 px: 40 px/m), y from -3 - 1.5 to 3 + 1.5; three caption lines (two + the legend).
  const double scale = 40, x0 = -1.5, y1 = 4.5;
  const int caption_h = 18 * 3 + 6;
  EXPECT_EQ(image.cols, 400);
  EXPECT_EQ(image.rows, caption_h + 9 * 40);
  auto u = [&](double x) { return (x - x0) * scale; };
  auto v = [&](double y) { return caption_h + (y1 - y) * scale; };
  // b -> c: the route only (green); a -> b: route and trajectory (red on top); b -> e: the
  // trajectory only (red); the start disc at a (blue); c -> d: neither.
  EXPECT_TRUE(near(image, u(3), v(0), vln::viz::kReferenceColour, 0));
  EXPECT_TRUE(near(image, u(1), v(0), vln::viz::kTrajectoryColour));
  EXPECT_TRUE(near(image, u(2), v(1.5), vln::viz::kTrajectoryColour));
  EXPECT_TRUE(near(image, u(0), v(0), vln::viz::kStartColour, 0));
  EXPECT_FALSE(near(image, u(5), v(0), vln::viz::kReferenceColour, 2));
  EXPECT_FALSE(near(image, u(5), v(0), vln::viz::kTrajectoryColour, 2));

  // Same input, same bytes.
  const auto again = temp_path("trajectory2.png");
  vln::viz::write_trajectory_png(again, graph, episode, walked, caption, style);
  EXPECT_EQ(vln::io::read_file(path), vln::io::read_file(again));
  std::filesystem::remove(path);
  std::filesystem::remove(again);

  walked.push_back({"zz", 0, 0});
  EXPECT_THROW(vln::viz::write_trajectory_png(path, graph, episode, walked, caption, style),
               vln::DataError);
  EXPECT_FALSE(std::filesystem::exists(path));
}

TEST(Viz, ChartsStackPanelsAndDrawEachSeriesInItsColour) {
  vln::viz::Chart loss{"loss", "iteration", "nats", {{"", {1, 2, 3, 4}, {2.0, 1.5, NAN, 1.0}}}};
  vln::viz::Chart val{
      "val",
      "iteration",
      "%",
      {{"val_seen SR", {100, 200}, {10, 20}}, {"val_unseen SR", {100, 200}, {5, 30}}}};
  const auto path = temp_path("charts.png");
  vln::viz::write_charts_png(path, {loss, val}, 640, 240);
  cv::Mat image = cv::imread(path, cv::IMREAD_COLOR);
  ASSERT_FALSE(image.empty());
  EXPECT_EQ(image.cols, 640);
  EXPECT_EQ(image.rows, 480);
  auto count = [&](Colour c, int row0, int row1) {
    int n = 0;
    for (int r = row0; r < row1; ++r)
      for (int col = 0; col < image.cols; ++col) n += is(image.at<cv::Vec3b>(r, col), c);
    return n;
  };
  // The loss panel (top) holds series 0 only; the validation panel (bottom) series 0 and 1.
  EXPECT_GT(count(vln::viz::series_colour(0), 0, 240), 50);
  EXPECT_EQ(count(vln::viz::series_colour(1), 0, 240), 0);
  EXPECT_GT(count(vln::viz::series_colour(1), 240, 480), 50);
  std::filesystem::remove(path);

  vln::viz::Chart bad{"bad", "x", "y", {{"s", {1, 2}, {1}}}};
  EXPECT_THROW(vln::viz::write_charts_png(path, {bad}), vln::DataError);
  EXPECT_THROW(vln::viz::write_charts_png(path, {}), vln::DataError);
  EXPECT_FALSE(std::filesystem::exists(path));
  // A chart with no finite point yet is drawn (empty axes), not an error.
  vln::viz::Chart empty{"empty", "x", "y", {{"s", {1}, {NAN}}}};
  EXPECT_NO_THROW(vln::viz::write_charts_png(path, {empty}));
  std::filesystem::remove(path);
}

}  // namespace
