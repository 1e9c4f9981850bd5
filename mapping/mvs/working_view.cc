#include <algorithm>
#include <cmath>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "mapping/mvs/internal.h"

namespace dnd::mvs_internal {

WorkingView PrepareWorkingView(const MvsView& view, const MvsOptions& options) {
  const std::string what = view.name.empty() ? std::string("MVS view") : "MVS view " + view.name;
  view.camera.Validate(what);
  if (view.image.empty()) throw InputError(what + ": image is empty");
  if (view.image.cols != view.camera.width || view.image.rows != view.camera.height)
    throw InputError(fmt::format("{}: image is {}x{} but its camera is {}x{}", what, view.image.cols,
                                 view.image.rows, view.camera.width, view.camera.height));
  if (view.image.type() != CV_8UC3 && view.image.type() != CV_8UC1)
    throw InputError(what + ": image must be 8-bit BGR or grey");
  if (view.points_in_world.size() != view.point_ids.size() && !view.point_ids.empty())
    throw InputError(what + ": points_in_world and point_ids differ in length");

  cv::Mat bgr;
  if (view.image.type() == CV_8UC1)
    cv::cvtColor(view.image, bgr, cv::COLOR_GRAY2BGR);
  else
    bgr = view.image;

  const Camera& cam = view.camera;
  const Camera pinhole =
      Camera::Pinhole(cam.width, cam.height, cam.FocalX(), cam.FocalY(), cam.PrincipalX(), cam.PrincipalY());
  if (cam.HasDistortion()) {
    // Each pinhole pixel samples the distorted image where the model puts its ray.
    const auto [map_x, map_y] = RemapBetweenCameras(pinhole, cam);
    cv::Mat undistorted;
    cv::remap(bgr, undistorted, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
    bgr = undistorted;
  }

  WorkingView w;
  const int longer = std::max(cam.width, cam.height);
  if (options.max_image_size > 0 && longer > options.max_image_size) {
    const double s = static_cast<double>(options.max_image_size) / longer;
    const int nw = std::max(1, static_cast<int>(std::lround(cam.width * s)));
    const int nh = std::max(1, static_cast<int>(std::lround(cam.height * s)));
    cv::Mat small;
    cv::resize(bgr, small, cv::Size(nw, nh), 0, 0, cv::INTER_AREA);
    w.bgr = small;
    w.camera = pinhole.Scaled(nw, nh);
  } else {
    w.bgr = bgr.clone();
    w.camera = pinhole;
  }
  cv::Mat gray8;
  cv::cvtColor(w.bgr, gray8, cv::COLOR_BGR2GRAY);
  gray8.convertTo(w.gray, CV_32FC1, 1.0 / 255.0);
  w.K = w.camera.CalibrationMatrix();
  w.K_inv = w.K.inverse();
  w.cam_from_world = view.cam_from_world;
  w.center_in_world = CameraCenterInWorld(view.cam_from_world);

  w.min_depth = options.min_depth;
  w.max_depth = options.max_depth;
  if (view.min_depth > 0 && view.max_depth > view.min_depth) {
    w.min_depth = view.min_depth;
    w.max_depth = view.max_depth;
  } else if (view.points_in_world.size() >= 10) {
    std::vector<double> z;
    for (const auto& p : view.points_in_world) {
      const double d = (view.cam_from_world * p).z();
      if (d > 1e-3) z.push_back(d);
    }
    if (z.size() >= 10) {
      std::sort(z.begin(), z.end());
      const double lo = z[static_cast<size_t>(0.02 * (z.size() - 1))];
      const double hi = z[static_cast<size_t>(0.98 * (z.size() - 1))];
      // Sparse points under-sample near and far surfaces: widen generously.
      w.min_depth = std::max(1e-2, 0.6 * lo);
      w.max_depth = std::max(w.min_depth * 1.5, 1.6 * hi);
    }
  }
  return w;
}

}  // namespace dnd::mvs_internal

namespace dnd {

std::pair<cv::Mat, cv::Mat> RemapBetweenCameras(const Camera& to, const Camera& from) {
  cv::Mat map_x(to.height, to.width, CV_32FC1), map_y(to.height, to.width, CV_32FC1);
  for (int y = 0; y < to.height; ++y)
    for (int x = 0; x < to.width; ++x) {
      const Eigen::Vector2d px = from.ImgFromCam(to.CamFromImg(Eigen::Vector2d(x, y)));
      map_x.at<float>(y, x) = static_cast<float>(px.x());
      map_y.at<float>(y, x) = static_cast<float>(px.y());
    }
  return {map_x, map_y};
}

}  // namespace dnd
