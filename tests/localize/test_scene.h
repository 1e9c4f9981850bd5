#pragma once
// A small rendered scene for localisation tests: a room of textured planes (floor,
// four walls, two pillars) ray-cast through any COLMAP camera model (distortion
// included, via Camera::CamFromImg), with analytic depth. A database built from it
// lifts each keypoint to 3D by casting its exact sub-pixel ray, as a depth-sensor
// map would, so the map's 2D-3D structure is exact.
#include <cmath>
#include <limits>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <opencv2/imgproc.hpp>

#include "core/camera.h"
#include "core/features.h"
#include "core/rigid3.h"
#include "localize/retrieval.h"
#include "mapping/map_bundle.h"

namespace dnd::test {

struct TexturedPlane {
  Eigen::Vector3d origin, u_axis, v_axis;  // unit, orthogonal axes
  double u_extent = 1, v_extent = 1;       // metres
  cv::Mat texture;                         // CV_8U, texels_per_m resolution
  double texels_per_m = 100;
};

// Random blobs, boxes and lines of random grey levels over a noisy base, blurred
// slightly: many repeatable SIFT features, distinct per seed.
inline cv::Mat MakeTexture(int width, int height, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> grey(20, 235), xs(0, width - 1), ys(0, height - 1), rad(3, 22);
  cv::Mat tex(height, width, CV_8U, cv::Scalar(128));
  cv::Mat noise(height / 8 + 1, width / 8 + 1, CV_8U);
  cv::randu(noise, 60, 200);
  cv::resize(noise, tex, tex.size(), 0, 0, cv::INTER_CUBIC);
  const int shapes = width * height / 150;
  for (int i = 0; i < shapes; ++i) {
    const cv::Point p(xs(rng), ys(rng));
    const int r = rad(rng);
    switch (rng() % 3) {
      case 0: cv::circle(tex, p, r, cv::Scalar(grey(rng)), cv::FILLED, cv::LINE_AA); break;
      case 1: cv::rectangle(tex, p, p + cv::Point(r, r * 2 / 3 + 2), cv::Scalar(grey(rng)), cv::FILLED); break;
      default: cv::line(tex, p, p + cv::Point(rad(rng) * 2, rad(rng)), cv::Scalar(grey(rng)), 2, cv::LINE_AA);
    }
  }
  cv::GaussianBlur(tex, tex, cv::Size(0, 0), 0.8);
  return tex;
}

struct RoomScene {
  std::vector<TexturedPlane> planes;

  // A plane from `origin` along `u` by u_extent and `v` by v_extent (metres), its
  // texture MakeTexture(..., texture_seed).
  void AddPlane(const Eigen::Vector3d& origin, const Eigen::Vector3d& u, const Eigen::Vector3d& v, double u_extent,
                double v_extent, uint32_t texture_seed) {
    TexturedPlane p;
    p.origin = origin;
    p.u_axis = u.normalized();
    p.v_axis = v.normalized();
    p.u_extent = u_extent;
    p.v_extent = v_extent;
    p.texture = MakeTexture(static_cast<int>(u_extent * p.texels_per_m), static_cast<int>(v_extent * p.texels_per_m),
                            texture_seed);
    planes.push_back(p);
  }

  // A 8 x 6 x 3 m room (z up), walls facing in, two 0.8 m square pillars.
  static RoomScene Make(uint32_t seed = 1) {
    RoomScene s;
    auto add = [&](Eigen::Vector3d o, Eigen::Vector3d u, Eigen::Vector3d v, double ue, double ve) {
      s.AddPlane(o, u, v, ue, ve, seed * 7919u + static_cast<uint32_t>(s.planes.size()));
    };
    const Eigen::Vector3d X = Eigen::Vector3d::UnitX(), Y = Eigen::Vector3d::UnitY(), Z = Eigen::Vector3d::UnitZ();
    add({-4, -3, 0}, X, Y, 8, 6);     // floor
    add({-4, -3, 0}, X, Z, 8, 3);     // wall y = -3
    add({-4, 3, 0}, X, Z, 8, 3);      // wall y = +3
    add({-4, -3, 0}, Y, Z, 6, 3);     // wall x = -4
    add({4, -3, 0}, Y, Z, 6, 3);      // wall x = +4
    for (const Eigen::Vector3d c : {Eigen::Vector3d(2.0, 1.2, 0), Eigen::Vector3d(-2.2, -1.0, 0)}) {
      const double h = 0.4;
      add(c + Eigen::Vector3d(-h, -h, 0), X, Z, 2 * h, 3);
      add(c + Eigen::Vector3d(-h, h, 0), X, Z, 2 * h, 3);
      add(c + Eigen::Vector3d(-h, -h, 0), Y, Z, 2 * h, 3);
      add(c + Eigen::Vector3d(h, -h, 0), Y, Z, 2 * h, 3);
    }
    return s;
  }

  // Nearest hit along a world ray; returns the distance factor t (point = c + t d)
  // and the plane / texture coordinates.
  bool Intersect(const Eigen::Vector3d& c, const Eigen::Vector3d& d, double* t_out, int* plane_out,
                 double* a_out, double* b_out) const {
    double best = std::numeric_limits<double>::infinity();
    for (int i = 0; i < static_cast<int>(planes.size()); ++i) {
      const TexturedPlane& p = planes[i];
      const Eigen::Vector3d n = p.u_axis.cross(p.v_axis);
      const double denom = d.dot(n);
      if (std::abs(denom) < 1e-12) continue;
      const double t = (p.origin - c).dot(n) / denom;
      if (t <= 1e-6 || t >= best) continue;
      const Eigen::Vector3d hit = c + t * d - p.origin;
      const double a = hit.dot(p.u_axis), b = hit.dot(p.v_axis);
      if (a < 0 || b < 0 || a > p.u_extent || b > p.v_extent) continue;
      best = t;
      *plane_out = i;
      *a_out = a;
      *b_out = b;
    }
    *t_out = best;
    return std::isfinite(best);
  }

  // The world point seen at `pixel` (through the camera model), if any.
  std::optional<Eigen::Vector3d> PointAt(const Camera& camera, const Rigid3d& cam_from_world,
                                         const Eigen::Vector2d& pixel) const {
    const Rigid3d world_from_cam = cam_from_world.Inverse();
    const Eigen::Vector3d d = world_from_cam.rotation * camera.CamFromImg(pixel);
    double t, a, b;
    int plane;
    if (!Intersect(world_from_cam.translation, d, &t, &plane, &a, &b)) return std::nullopt;
    return world_from_cam.translation + t * d;
  }

  // 8-bit BGR rendering (bilinear texture lookup) and z-depth in metres.
  void Render(const Camera& camera, const Rigid3d& cam_from_world, cv::Mat* image, cv::Mat* depth = nullptr) const {
    const Rigid3d world_from_cam = cam_from_world.Inverse();
    const Eigen::Matrix3d R = world_from_cam.RotationMatrix();
    const Eigen::Vector3d c = world_from_cam.translation;
    cv::Mat grey(camera.height, camera.width, CV_8U, cv::Scalar(0));
    if (depth) *depth = cv::Mat(camera.height, camera.width, CV_32F, cv::Scalar(0));
    for (int y = 0; y < camera.height; ++y) {
      for (int x = 0; x < camera.width; ++x) {
        const Eigen::Vector3d ray_in_cam = camera.CamFromImg(Eigen::Vector2d(x, y));  // z = 1
        double t, a, b;
        int plane;
        if (!Intersect(c, R * ray_in_cam, &t, &plane, &a, &b)) continue;
        const TexturedPlane& p = planes[plane];
        const double tu = a * p.texels_per_m - 0.5, tv = b * p.texels_per_m - 0.5;
        const int u0 = std::clamp(static_cast<int>(std::floor(tu)), 0, p.texture.cols - 2);
        const int v0 = std::clamp(static_cast<int>(std::floor(tv)), 0, p.texture.rows - 2);
        const double fu = std::clamp(tu - u0, 0.0, 1.0), fv = std::clamp(tv - v0, 0.0, 1.0);
        const auto T = [&](int vv, int uu) { return static_cast<double>(p.texture.at<uint8_t>(vv, uu)); };
        const double value = (1 - fv) * ((1 - fu) * T(v0, u0) + fu * T(v0, u0 + 1)) +
                             fv * ((1 - fu) * T(v0 + 1, u0) + fu * T(v0 + 1, u0 + 1));
        grey.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(value);
        if (depth) depth->at<float>(y, x) = static_cast<float>(t * ray_in_cam.z());
      }
    }
    cv::cvtColor(grey, *image, cv::COLOR_GRAY2BGR);
  }
};

// A camera at `centre` looking horizontally at yaw (radians from +x), pitched down by
// `pitch` radians; world z is up, camera y is down.
inline Rigid3d LookingPose(const Eigen::Vector3d& centre, double yaw, double pitch = 0.15) {
  const Eigen::Vector3d forward(std::cos(yaw) * std::cos(pitch), std::sin(yaw) * std::cos(pitch), -std::sin(pitch));
  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d x_cam = forward.cross(up).normalized();  // right
  const Eigen::Vector3d y_cam = forward.cross(x_cam).normalized();  // down
  Eigen::Matrix3d world_from_cam_rot;
  world_from_cam_rot << x_cam, y_cam, forward;
  const Eigen::Matrix3d R = world_from_cam_rot.transpose();
  return Rigid3d(Eigen::Quaterniond(R), -R * centre);
}

// TUM fr1's calibrated colour camera (FULL_OPENCV), so distortion is exercised.
inline Camera TumFr1Camera() {
  return Camera::FromModel("FULL_OPENCV", 640, 480,
                           {517.3, 516.5, 318.6, 255.3, 0.2624, -0.9531, -0.0054, 0.0026, 1.1633, 0, 0, 0});
}

// Database images rendered at `poses`, RootSIFT extracted, every keypoint lifted to
// its own 3D point by ray casting (with its pixel's colour), and the retrieval
// index built.
inline MapBundle BuildRoomMap(const RoomScene& scene, const Camera& camera, const std::vector<Rigid3d>& poses,
                              const FeatureOptions& features = {}, const RetrievalOptions& retrieval = {}) {
  MapBundle map;
  map.cameras["cam"] = camera;
  for (size_t i = 0; i < poses.size(); ++i) {
    cv::Mat image;
    scene.Render(camera, poses[i], &image);
    Features f = ExtractRootSift(image, features);
    MapImage db;
    db.name = "db/" + std::to_string(i) + ".png";
    db.camera_id = "cam";
    db.cam_from_world = poses[i];
    db.keypoints = f.keypoints;
    db.descriptors = f.descriptors;
    for (const cv::KeyPoint& kp : f.keypoints) {
      const auto p = scene.PointAt(camera, poses[i], Eigen::Vector2d(kp.pt.x, kp.pt.y));
      if (!p) {
        db.point_ids.push_back(-1);
        continue;
      }
      MapPoint mp;
      mp.point_in_world = p->cast<float>();
      mp.track_length = 1;
      // The keypoint's pixel, as a depth-lifted map point's colour (the render check).
      const cv::Vec3b bgr = image.at<cv::Vec3b>(std::clamp(static_cast<int>(std::lround(kp.pt.y)), 0, image.rows - 1),
                                                std::clamp(static_cast<int>(std::lround(kp.pt.x)), 0, image.cols - 1));
      mp.color << bgr[2], bgr[1], bgr[0];
      db.point_ids.push_back(static_cast<int32_t>(map.points.size()));
      map.points.push_back(mp);
    }
    map.images.push_back(std::move(db));
  }
  BuildRetrievalIndex(&map, retrieval);
  return map;
}

// Database poses: a ring of cameras around the room centre looking outwards.
inline std::vector<Rigid3d> RingPoses(int count, double radius, double height, double yaw_offset = 0.0) {
  std::vector<Rigid3d> poses;
  for (int i = 0; i < count; ++i) {
    const double yaw = yaw_offset + 2.0 * M_PI * i / count;
    const Eigen::Vector3d centre(radius * std::cos(yaw), radius * std::sin(yaw), height);
    poses.push_back(LookingPose(centre, yaw));
  }
  return poses;
}

}  // namespace dnd::test
