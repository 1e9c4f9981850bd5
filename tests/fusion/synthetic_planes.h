#pragma once
// A tiny analytic scene for fusion and MVS tests: textured planes (infinite or
// rectangular) rendered by ray casting with exact z-depth and normals. World frame:
// x right, y down, z forward (so an identity pose looks down +z).
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/rigid3.h"

namespace dnd::test {

struct SynthPlane {
  Eigen::Vector3d normal;  // unit
  double offset = 0;       // plane: normal . x = offset
  Eigen::Vector3d origin;  // a point on the plane (texture origin, rectangle centre)
  Eigen::Vector3d axis_u, axis_v;  // in-plane unit axes (texture coordinates)
  double half_u = 0, half_v = 0;   // rectangle half-extents, 0 = unbounded
  uint32_t seed = 1;
};

inline SynthPlane MakePlane(const Eigen::Vector3d& origin, const Eigen::Vector3d& axis_u, const Eigen::Vector3d& axis_v,
                            double half_u, double half_v, uint32_t seed) {
  SynthPlane p;
  p.origin = origin;
  p.axis_u = axis_u.normalized();
  p.axis_v = (axis_v - axis_v.dot(p.axis_u) * p.axis_u).normalized();
  p.normal = p.axis_u.cross(p.axis_v).normalized();
  p.offset = p.normal.dot(origin);
  p.half_u = half_u;
  p.half_v = half_v;
  p.seed = seed;
  return p;
}

// Back wall at z = 4, floor at y = 1, and a slanted panel in front of the wall.
inline std::vector<SynthPlane> MakePlanesScene() {
  std::vector<SynthPlane> planes;
  planes.push_back(MakePlane({0, 0, 4}, {1, 0, 0}, {0, 1, 0}, 0, 0, 11));
  planes.push_back(MakePlane({0, 1, 2}, {1, 0, 0}, {0, 0, 1}, 0, 0, 23));
  planes.push_back(MakePlane({-0.5, -0.1, 2.8}, Eigen::Vector3d(1, 0, 0.6), {0, 1, 0}, 0.5, 0.4, 37));
  return planes;
}

inline double HashToUnit(int64_t i, int64_t j, uint32_t seed) {
  uint64_t h = static_cast<uint64_t>(i) * 0x9e3779b97f4a7c15ULL ^ static_cast<uint64_t>(j) * 0xc2b2ae3d27d4eb4fULL ^
               (static_cast<uint64_t>(seed) << 32);
  h ^= h >> 33;
  h *= 0xff51afd7ed558ccdULL;
  h ^= h >> 33;
  h *= 0xc4ceb9fe1a85ec53ULL;
  h ^= h >> 33;
  return static_cast<double>(h >> 11) * (1.0 / 9007199254740992.0);
}

// Multi-octave value noise in [0, 1], smooth within a cell.
inline double ValueNoise(double u, double v, uint32_t seed) {
  double sum = 0, norm = 0, cell = 0.16, amp = 1.0;
  for (int octave = 0; octave < 4; ++octave) {
    const double x = u / cell, y = v / cell;
    const double fx = std::floor(x), fy = std::floor(y);
    const int64_t ix = static_cast<int64_t>(fx), iy = static_cast<int64_t>(fy);
    double tx = x - fx, ty = y - fy;
    tx = tx * tx * (3 - 2 * tx);
    ty = ty * ty * (3 - 2 * ty);
    const uint32_t s = seed * 31 + octave;
    const double a = HashToUnit(ix, iy, s), b = HashToUnit(ix + 1, iy, s);
    const double c = HashToUnit(ix, iy + 1, s), d = HashToUnit(ix + 1, iy + 1, s);
    sum += amp * ((1 - ty) * ((1 - tx) * a + tx * b) + ty * ((1 - tx) * c + tx * d));
    norm += amp;
    cell *= 0.5;
    amp *= 0.7;
  }
  return sum / norm;
}

struct SynthView {
  Camera camera;
  Rigid3d cam_from_world;
  cv::Mat image;   // CV_8UC3 BGR
  cv::Mat depth;   // CV_32FC1 z-depth, 0 where nothing is hit
  cv::Mat normal;  // CV_32FC3 camera frame, facing the camera
};

// cam_from_world for a camera at `center` looking at `target` (y down in the image).
inline Rigid3d LookAt(const Eigen::Vector3d& center, const Eigen::Vector3d& target,
                      const Eigen::Vector3d& down_hint = Eigen::Vector3d(0, 1, 0)) {
  const Eigen::Vector3d z = (target - center).normalized();
  const Eigen::Vector3d x = down_hint.cross(z).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d world_from_cam;
  world_from_cam.col(0) = x;
  world_from_cam.col(1) = y;
  world_from_cam.col(2) = z;
  const Eigen::Matrix3d R = world_from_cam.transpose();
  return Rigid3d::FromMatrix(R, -R * center);
}

// Nearest hit along a ray; returns the ray parameter or +inf.
inline double Intersect(const std::vector<SynthPlane>& planes, const Eigen::Vector3d& origin,
                        const Eigen::Vector3d& dir, int* which) {
  double best = std::numeric_limits<double>::infinity();
  for (int k = 0; k < static_cast<int>(planes.size()); ++k) {
    const SynthPlane& p = planes[k];
    const double denom = p.normal.dot(dir);
    if (std::abs(denom) < 1e-12) continue;
    const double t = (p.offset - p.normal.dot(origin)) / denom;
    if (t <= 1e-6 || t >= best) continue;
    if (p.half_u > 0) {
      const Eigen::Vector3d rel = origin + t * dir - p.origin;
      if (std::abs(rel.dot(p.axis_u)) > p.half_u || std::abs(rel.dot(p.axis_v)) > p.half_v) continue;
    }
    best = t;
    *which = k;
  }
  return best;
}

// Renders colour (2x2 supersampled), exact depth and normals. Pixel rays follow
// the camera model (distortion included), depth is z-depth.
inline SynthView RenderView(const std::vector<SynthPlane>& planes, const Camera& camera, const Rigid3d& cam_from_world) {
  SynthView view;
  view.camera = camera;
  view.cam_from_world = cam_from_world;
  view.image = cv::Mat(camera.height, camera.width, CV_8UC3);
  view.depth = cv::Mat(camera.height, camera.width, CV_32FC1, cv::Scalar(0));
  view.normal = cv::Mat(camera.height, camera.width, CV_32FC3, cv::Scalar(0, 0, 0));
  const Eigen::Matrix3d R_world_from_cam = cam_from_world.RotationMatrix().transpose();
  const Eigen::Vector3d center = CameraCenterInWorld(cam_from_world);
  for (int y = 0; y < camera.height; ++y)
    for (int x = 0; x < camera.width; ++x) {
      Eigen::Vector3d rgb = Eigen::Vector3d::Zero();
      for (int sy = 0; sy < 2; ++sy)
        for (int sx = 0; sx < 2; ++sx) {
          const Eigen::Vector3d ray_cam = camera.CamFromImg(Eigen::Vector2d(x - 0.25 + 0.5 * sx, y - 0.25 + 0.5 * sy));
          const Eigen::Vector3d dir = R_world_from_cam * ray_cam;
          int k = -1;
          const double t = Intersect(planes, center, dir, &k);
          if (k < 0) continue;
          const Eigen::Vector3d hit = center + t * dir - planes[k].origin;
          const double u = hit.dot(planes[k].axis_u), v = hit.dot(planes[k].axis_v);
          for (int c = 0; c < 3; ++c) rgb[c] += 255.0 * (0.15 + 0.8 * ValueNoise(u, v, planes[k].seed * 3 + c));
        }
      rgb /= 4.0;
      view.image.at<cv::Vec3b>(y, x) = cv::Vec3b(cv::saturate_cast<uint8_t>(rgb[2]), cv::saturate_cast<uint8_t>(rgb[1]),
                                                 cv::saturate_cast<uint8_t>(rgb[0]));
      const Eigen::Vector3d ray_cam = camera.CamFromImg(Eigen::Vector2d(x, y));
      int k = -1;
      const double t = Intersect(planes, center, R_world_from_cam * ray_cam, &k);
      if (k < 0) continue;
      // ray_cam has z = 1, so the ray parameter is the z-depth.
      view.depth.at<float>(y, x) = static_cast<float>(t);
      Eigen::Vector3d n = cam_from_world.rotation * planes[k].normal;
      if (n.dot(ray_cam) > 0) n = -n;
      view.normal.at<cv::Vec3f>(y, x) = cv::Vec3f(n.x(), n.y(), n.z());
    }
  return view;
}

// A row of cameras along x at z = 0, looking at a point on the back wall.
inline std::vector<SynthView> RenderPlanesViews(int count, int width, int height, double spacing,
                                                const std::vector<SynthPlane>& planes) {
  const double f = 0.9 * width;
  const Camera camera = Camera::Pinhole(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0);
  std::vector<SynthView> views;
  for (int i = 0; i < count; ++i) {
    const double x = (i - (count - 1) / 2.0) * spacing;
    const double y = -0.1 + 0.05 * ((i % 2) ? 1 : -1);
    views.push_back(RenderView(planes, camera, LookAt({x, y, 0}, {0.2 * x, 0.2, 4})));
  }
  return views;
}

}  // namespace dnd::test
