#include "depth/reproject_map.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace dnd {

bool ReprojectOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (splat_radius < 0 || splat_radius > 10) return fail("splat_radius must be in [0, 10] pixels");
  if (!(see_through_ratio > 0)) return fail("see_through_ratio must be > 0");
  if (see_through_window < 1) return fail("see_through_window must be >= 1 pixel");
  if (!(occlusion_footprint >= 0)) return fail("occlusion_footprint must be >= 0 m");
  if (max_footprint_px < 1 || max_footprint_px > 64) return fail("max_footprint_px must be in [1, 64]");
  if (!(min_depth > 0) || !(max_depth > min_depth))
    return fail("depth range must satisfy 0 < min_depth < max_depth");
  return true;
}

namespace {

// A point's candidate pixel after projection.
struct Projected {
  int u, v;
  float depth;
  int index;  // into the concatenation [points, dense]
};

// Bounds of the normalised image plane that the image covers, with a margin. High
// order distortion polynomials (FULL_OPENCV's rational model) fold back outside
// the calibrated field of view, so a point far outside it can land inside the
// image; comparing its undistorted coordinates against the field of view first
// keeps such points out.
struct FieldOfView {
  double x_min, x_max, y_min, y_max;
};

FieldOfView ComputeFieldOfView(const Camera& camera) {
  FieldOfView fov{std::numeric_limits<double>::max(), std::numeric_limits<double>::lowest(),
                  std::numeric_limits<double>::max(), std::numeric_limits<double>::lowest()};
  const int steps = 32;
  const double w = camera.width - 1, h = camera.height - 1;
  for (int i = 0; i <= steps; ++i) {
    const double s = static_cast<double>(i) / steps;
    const Eigen::Vector2d border[4] = {{s * w, 0.0}, {s * w, h}, {0.0, s * h}, {w, s * h}};
    for (const auto& pixel : border) {
      const Eigen::Vector3d ray = camera.CamFromImg(pixel);
      // A border pixel beyond the distortion model's reach does not round-trip.
      if (!ray.allFinite() || (camera.ImgFromCam(ray) - pixel).norm() > 0.5) continue;
      fov.x_min = std::min(fov.x_min, ray.x());
      fov.x_max = std::max(fov.x_max, ray.x());
      fov.y_min = std::min(fov.y_min, ray.y());
      fov.y_max = std::max(fov.y_max, ray.y());
    }
  }
  if (fov.x_min > fov.x_max || fov.y_min > fov.y_max) {  // no usable border: no limit
    const double inf = std::numeric_limits<double>::infinity();
    return {-inf, inf, -inf, inf};
  }
  // 5 % margin: splatting reaches a pixel or two beyond the border anyway.
  const double mx = 0.05 * (fov.x_max - fov.x_min), my = 0.05 * (fov.y_max - fov.y_min);
  fov.x_min -= mx, fov.x_max += mx, fov.y_min -= my, fov.y_max += my;
  return fov;
}

}  // namespace

SparsePrior ReprojectMap(const MapBundle& map, const Camera& camera,
                         const Rigid3d& cam_from_world, const ReprojectOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("ReprojectOptions: " + why);
  camera.Validate("ReprojectMap camera");

  const int width = camera.width, height = camera.height;
  const int num_sparse = static_cast<int>(map.points.size());
  const int num_dense = options.use_dense ? static_cast<int>(map.dense.size()) : 0;
  const Eigen::Matrix3d R = cam_from_world.RotationMatrix();
  const Eigen::Vector3d t = cam_from_world.translation;
  const FieldOfView fov = ComputeFieldOfView(camera);
  const bool distorted = camera.HasDistortion();

  // Projection is independent per point; the z-buffer below is serial.
  std::vector<Projected> projected(num_sparse + num_dense);
  std::vector<uint8_t> keep(projected.size(), 0);
  cv::parallel_for_(cv::Range(0, num_sparse + num_dense), [&](const cv::Range& range) {
    for (int i = range.start; i < range.end; ++i) {
      const Eigen::Vector3d point_in_world =
          (i < num_sparse ? map.points[i].point_in_world : map.dense[i - num_sparse].point_in_world)
              .cast<double>();
      const Eigen::Vector3d point_in_cam = R * point_in_world + t;
      const double z = point_in_cam.z();
      if (!(z >= options.min_depth && z <= options.max_depth)) continue;
      const double x = point_in_cam.x() / z, y = point_in_cam.y() / z;
      if (x < fov.x_min || x > fov.x_max || y < fov.y_min || y > fov.y_max) continue;
      const Eigen::Vector2d pixel = camera.ImgFromCam(point_in_cam);
      if (distorted) {
        // Inside the field of view the distortion may still fold (its polynomial
        // turns back); a folded point does not unproject to its own ray.
        const Eigen::Vector3d ray = camera.CamFromImg(pixel);
        if (!ray.allFinite() || std::abs(ray.x() - x) + std::abs(ray.y() - y) > 1e-3) continue;
      }
      const int u = static_cast<int>(std::lround(pixel.x()));
      const int v = static_cast<int>(std::lround(pixel.y()));
      if (u < -options.splat_radius || v < -options.splat_radius ||
          u >= width + options.splat_radius || v >= height + options.splat_radius)
        continue;
      projected[i] = {u, v, static_cast<float>(z), i};
      keep[i] = 1;
    }
  });

  cv::Mat zbuffer(height, width, CV_32F, cv::Scalar(0));
  cv::Mat winner(height, width, CV_32S, cv::Scalar(-1));
  const int r = options.splat_radius;
  for (size_t i = 0; i < projected.size(); ++i) {
    if (!keep[i]) continue;
    const Projected& p = projected[i];
    for (int v = std::max(0, p.v - r); v <= std::min(height - 1, p.v + r); ++v) {
      float* z_row = zbuffer.ptr<float>(v);
      int* id_row = winner.ptr<int>(v);
      for (int u = std::max(0, p.u - r); u <= std::min(width - 1, p.u + r); ++u) {
        if (z_row[u] == 0.f || p.depth < z_row[u]) {
          z_row[u] = p.depth;
          id_row[u] = p.index;
        }
      }
    }
  }

  // See-through test: with a sparse cloud the front surface does not cover its
  // pixels, so points of the surfaces behind it show through the gaps. A point much
  // farther than the nearest depth in its neighbourhood is such a point.
  cv::Mat for_min = zbuffer.clone();
  for_min.setTo(std::numeric_limits<float>::max(), zbuffer == 0);
  cv::Mat local_min;
  const int window = options.see_through_window | 1;  // odd
  cv::erode(for_min, local_min, cv::getStructuringElement(cv::MORPH_RECT, {window, window}));

  // Footprint occlusion (see ReprojectOptions): points are binned by footprint
  // size into power-of-two levels; per level a min filter of that size spreads
  // each point's depth over its footprint, so the cost does not grow with the
  // number of points.
  if (options.occlusion_footprint > 0) {
    const double focal = camera.FocalX();
    std::vector<cv::Mat> levels;
    std::vector<int> level_radius;
    for (int radius = 1; radius <= options.max_footprint_px; radius *= 2) {
      levels.emplace_back(height, width, CV_32F, cv::Scalar(std::numeric_limits<float>::max()));
      level_radius.push_back(radius);
    }
    for (size_t i = 0; i < projected.size(); ++i) {
      if (!keep[i]) continue;
      const Projected& p = projected[i];
      if (p.u < 0 || p.v < 0 || p.u >= width || p.v >= height) continue;
      const double footprint = focal * options.occlusion_footprint / p.depth;
      int level = 0;
      while (level + 1 < static_cast<int>(levels.size()) && level_radius[level + 1] <= footprint) ++level;
      float& z = levels[level].at<float>(p.v, p.u);
      z = std::min(z, p.depth);
    }
    for (size_t l = 0; l < levels.size(); ++l) {
      const int size = 2 * level_radius[l] + 1;
      cv::Mat spread;
      cv::erode(levels[l], spread, cv::getStructuringElement(cv::MORPH_RECT, {size, size}));
      local_min = cv::min(local_min, spread);
    }
  }

  SparsePrior prior;
  prior.depth = cv::Mat(height, width, CV_32F, cv::Scalar(0));
  prior.mask = cv::Mat(height, width, CV_8U, cv::Scalar(0));
  prior.color = cv::Mat(height, width, CV_8UC3, cv::Scalar(0, 0, 0));
  prior.point_id = cv::Mat(height, width, CV_32S, cv::Scalar(-1));
  std::vector<uint8_t> survived(projected.size(), 0);
  const float ratio = static_cast<float>(1.0 + options.see_through_ratio);
  for (int v = 0; v < height; ++v) {
    const float* z_row = zbuffer.ptr<float>(v);
    const float* min_row = local_min.ptr<float>(v);
    const int* id_row = winner.ptr<int>(v);
    for (int u = 0; u < width; ++u) {
      const float z = z_row[u];
      if (z == 0.f || z > ratio * min_row[u]) continue;
      const int index = id_row[u];
      prior.depth.at<float>(v, u) = z;
      prior.mask.at<uint8_t>(v, u) = 255;
      const auto& rgb = index < num_sparse ? map.points[index].color : map.dense[index - num_sparse].color;
      prior.color.at<cv::Vec3b>(v, u) = cv::Vec3b(rgb[2], rgb[1], rgb[0]);
      prior.point_id.at<int>(v, u) = index < num_sparse ? index : -2;
      survived[index] = 1;
    }
  }
  prior.num_points = static_cast<int>(std::count(survived.begin(), survived.end(), 1));
  return prior;
}

}  // namespace dnd
