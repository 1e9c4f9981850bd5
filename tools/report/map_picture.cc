#include "tools/report/map_picture.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Eigenvalues>
#include <opencv2/imgproc.hpp>

#include "core/colorize.h"
#include "core/plane3d.h"
#include "mapping/floor_plane.h"

namespace dnd {
namespace {

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1)));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

struct ColoredPoint {
  Eigen::Vector3d p;
  cv::Vec3b bgr;
};

}  // namespace

Eigen::Vector3d EstimateUpAxis(const MapBundle& map) {
  std::vector<Rigid3d> cam_from_world;
  for (const auto& image : map.images) cam_from_world.push_back(image.cam_from_world);
  if (const std::optional<Eigen::Vector3d> up = CameraUpDirection(cam_from_world)) return *up;
  // No cameras: a venue is wider than it is high, so its points spread least along up.
  std::vector<Eigen::Vector3d> points;
  for (const auto& p : map.points) points.push_back(p.point_in_world.cast<double>());
  const std::optional<PlaneFit> fit = FitPlane(points);
  return fit ? fit->plane.normal() : Eigen::Vector3d::UnitZ();
}

cv::Mat RenderMapPicture(const MapBundle& map, const MapPictureOptions& options) {
  const int w = std::max(16, options.width), h = std::max(16, options.height);
  std::vector<ColoredPoint> points;
  const size_t total = map.points.size() + map.dense.size();
  const size_t stride = std::max<size_t>(1, total / std::max(1, options.max_points) + 1);
  size_t index = 0;
  for (const auto& p : map.points) {
    if (index++ % stride) continue;
    points.push_back({p.point_in_world.cast<double>(), cv::Vec3b(p.color[2], p.color[1], p.color[0])});
  }
  for (const auto& p : map.dense) {
    if (index++ % stride) continue;
    points.push_back({p.point_in_world.cast<double>(), cv::Vec3b(p.color[2], p.color[1], p.color[0])});
  }
  if (points.empty()) {
    cv::Mat empty(h, w, CV_8UC3, cv::Scalar(90, 90, 90));
    cv::putText(empty, "map has no points", cv::Point(20, h / 2), cv::FONT_HERSHEY_SIMPLEX, 0.8,
                cv::Scalar(255, 255, 255), 2);
    return empty;
  }

  // View frame: up, the cloud's main horizontal axis, then azimuth and elevation.
  const Eigen::Vector3d up = EstimateUpAxis(map);
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : points) mean += p.p;
  mean /= points.size();
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : points) {
    Eigen::Vector3d d = p.p - mean;
    d -= d.dot(up) * up;
    cov += d * d.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(cov);
  Eigen::Vector3d major = solver.eigenvectors().col(2);
  major = (major - major.dot(up) * up).normalized();
  if (!major.allFinite()) major = up.unitOrthogonal();
  const double az = options.azimuth_deg * M_PI / 180, el = options.elevation_deg * M_PI / 180;
  const Eigen::Vector3d side = up.cross(major).normalized();
  // Horizontal direction the viewer looks along, then tilted down by the elevation.
  const Eigen::Vector3d horizontal = std::cos(az) * side + std::sin(az) * major;
  const Eigen::Vector3d view = (std::cos(el) * horizontal - std::sin(el) * up).normalized();
  const Eigen::Vector3d right = view.cross(up).normalized();
  const Eigen::Vector3d screen_up = right.cross(view).normalized();

  std::vector<double> xs, ys;
  xs.reserve(points.size());
  ys.reserve(points.size());
  for (const auto& p : points) {
    xs.push_back((p.p - mean).dot(right));
    ys.push_back((p.p - mean).dot(screen_up));
  }
  const double x0 = Percentile(xs, 0.01), x1 = Percentile(xs, 0.99);
  const double y0 = Percentile(ys, 0.01), y1 = Percentile(ys, 0.99);
  const double margin = 0.06;
  const double scale = std::min(w * (1 - 2 * margin) / std::max(1e-6, x1 - x0),
                                h * (1 - 2 * margin) / std::max(1e-6, y1 - y0));
  const double cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
  auto to_pixel = [&](const Eigen::Vector3d& p, double* depth) {
    const Eigen::Vector3d d = p - mean;
    if (depth) *depth = d.dot(view);
    return cv::Point2d(w / 2.0 + (d.dot(right) - cx) * scale, h / 2.0 - (d.dot(screen_up) - cy) * scale);
  };

  std::vector<double> heights;
  heights.reserve(points.size());
  for (const auto& p : points) heights.push_back(p.p.dot(up));
  const double h_low = Percentile(heights, 0.01);
  cv::Mat zbuf(h, w, CV_64F, cv::Scalar(std::numeric_limits<double>::infinity()));
  cv::Mat height_img(h, w, CV_32F, cv::Scalar(0));
  cv::Mat rgb_img(h, w, CV_8UC3, cv::Scalar(40, 40, 40));
  const int r = std::max(0, options.splat_radius);
  for (size_t i = 0; i < points.size(); ++i) {
    double depth;
    const cv::Point2d px = to_pixel(points[i].p, &depth);
    const int u = static_cast<int>(std::lround(px.x)), v = static_cast<int>(std::lround(px.y));
    for (int dv = -r; dv <= r; ++dv) {
      for (int du = -r; du <= r; ++du) {
        const int uu = u + du, vv = v + dv;
        if (uu < 0 || vv < 0 || uu >= w || vv >= h) continue;
        double& z = zbuf.at<double>(vv, uu);
        if (depth >= z) continue;
        z = depth;
        // Shifted so that the lowest heights stay > 0 (0 means "no point" to ColorizeDepth).
        height_img.at<float>(vv, uu) = static_cast<float>(std::max(0.01, heights[i] - h_low + 0.01));
        rgb_img.at<cv::Vec3b>(vv, uu) = points[i].bgr;
      }
    }
  }
  cv::Mat picture;
  if (options.color_by_height) {
    ColorizeOptions colorize;
    colorize.unit = "m above floor";
    picture = ColorizeDepth(height_img, colorize);
  } else {
    picture = rgb_img;
  }
  if (options.draw_cameras) {
    for (const auto& image : map.images) {
      const cv::Point2d px = to_pixel(CameraCenterInWorld(image.cam_from_world), nullptr);
      const cv::Point c(static_cast<int>(std::lround(px.x)), static_cast<int>(std::lround(px.y)));
      if (c.x < 0 || c.y < 0 || c.x >= w || c.y >= h) continue;
      cv::circle(picture, c, 3, cv::Scalar(0, 0, 0), cv::FILLED, cv::LINE_AA);
      cv::circle(picture, c, 2, cv::Scalar(255, 255, 255), cv::FILLED, cv::LINE_AA);
    }
  }
  return picture;
}

}  // namespace dnd
