#include "preview.hpp"

#include <opencv2/imgproc.hpp>

#include "vln/core/error.hpp"
#include "vln/viz/pictures.hpp"

namespace vln::world {
namespace {

cv::Scalar bgr(const std::array<std::uint8_t, 3>& rgb) {
  return cv::Scalar(rgb[2], rgb[1], rgb[0]);
}

cv::Scalar room_colour(RoomType type) {
  static const std::array<std::uint8_t, 3> colours[kRoomTypeCount] = {
      {{200, 170, 230}}, {{160, 210, 240}}, {{250, 220, 150}}, {{190, 230, 170}},
      {{250, 190, 160}}, {{215, 215, 215}}, {{230, 230, 160}}, {{170, 230, 220}}};
  return bgr(colours[static_cast<int>(type)]);
}

void write_png(const std::string& path, const cv::Mat& image) {
  viz::write_png_bgr(path, image.data, image.cols, image.rows, image.step[0]);
}

}  // namespace

void write_map_png(const std::string& path, const House& house, const NavGraph& graph, double ppm) {
  const double margin = 0.5;
  int w = static_cast<int>((house.footprint.width() + 2 * margin) * ppm);
  int h = static_cast<int>((house.footprint.height() + 2 * margin) * ppm);
  cv::Mat img(h, w, CV_8UC3, cv::Scalar(255, 255, 255));
  auto px = [&](double x, double y) {
    return cv::Point(static_cast<int>(std::lround((x - house.footprint.x0 + margin) * ppm)),
                     static_cast<int>(std::lround((house.footprint.y1 - y + margin) * ppm)));
  };
  for (const Room& r : house.rooms) {
    cv::rectangle(img, px(r.bounds.x0, r.bounds.y1), px(r.bounds.x1, r.bounds.y0),
                  room_colour(r.type), cv::FILLED);
    cv::putText(img, room_type_name(r.type), px(r.bounds.x0 + 0.15, r.bounds.y1 - 0.35),
                cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(60, 60, 60), 1, cv::LINE_AA);
  }
  for (const Object& o : house.objects) {
    cv::Point a = px(o.cx - o.sx / 2, o.cy + o.sy / 2), b = px(o.cx + o.sx / 2, o.cy - o.sy / 2);
    cv::rectangle(img, a, b, bgr(colour(o.colour).rgb), cv::FILLED);
    cv::rectangle(img, a, b, cv::Scalar(40, 40, 40), 1);
  }
  int wall_px = std::max(2, static_cast<int>(kWallThickness * ppm));
  for (const Wall& wall : house.walls) {
    if (wall.z0 > 0) continue;  // lintels above doors
    cv::line(img, px(wall.x0, wall.y0), px(wall.x1, wall.y1), cv::Scalar(30, 30, 30), wall_px);
  }
  const auto& vps = graph.viewpoints;
  for (std::size_t i = 0; i < vps.size(); ++i)
    for (std::uint32_t j : graph.connectivity.neighbors(i))  // ascending: each edge once, i < j
      if (j > i)
        cv::line(img, px(vps[i].position[0], vps[i].position[1]),
                 px(vps[j].position[0], vps[j].position[1]), cv::Scalar(200, 90, 20), 2,
                 cv::LINE_AA);
  for (const Viewpoint& v : vps) {
    cv::Point c = px(v.position[0], v.position[1]);
    if (v.door >= 0)
      cv::rectangle(img, c - cv::Point(4, 4), c + cv::Point(4, 4), cv::Scalar(20, 20, 200),
                    cv::FILLED);
    else
      cv::circle(img, c, 5, cv::Scalar(20, 20, 200), cv::FILLED, cv::LINE_AA);
  }
  write_png(path, img);
}

void write_rgb_png(const std::string& path, const ViewImage& image) {
  VLN_CHECK(image.rgb.size() == static_cast<std::size_t>(3 * image.width * image.height),
            "image buffer size");
  cv::Mat rgb(image.height, image.width, CV_8UC3, const_cast<std::uint8_t*>(image.rgb.data()));
  cv::Mat out;
  cv::cvtColor(rgb, out, cv::COLOR_RGB2BGR);
  write_png(path, out);
}

}  // namespace vln::world
