#pragma once
// A tiny analytic scene for mapping tests: a textured box room (x in [-4, 4],
// y in [-3, 3], z in [0, 3], world z-up, floor z = 0) with one textured low kiosk box (its top well below the cameras, so that no surface is seen at a grazing angle)
// inside, ray-cast at any pose through any core/camera.h model, with exact z-depth.
// Written as a kapture (DESIGN.md §4) with camera "cam0" and depth sensor
// "cam0_depth", so BuildMap runs on it like on a real recording.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <fmt/format.h>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/depth_io.h"
#include "core/rigid3.h"
#include "datasets/kapture.h"
#include "mapping/map_bundle.h"

namespace dnd::test {

inline uint32_t MiniHash(int32_t x, int32_t y, uint32_t seed) {
  uint32_t h = static_cast<uint32_t>(x) * 374761393u + static_cast<uint32_t>(y) * 668265263u + seed * 2246822519u;
  h = (h ^ (h >> 13)) * 1274126177u;
  return h ^ (h >> 16);
}

inline double MiniValueNoise(double x, double y, uint32_t seed) {
  const int ix = static_cast<int>(std::floor(x)), iy = static_cast<int>(std::floor(y));
  const double fx = x - ix, fy = y - iy;
  const double sx = fx * fx * (3 - 2 * fx), sy = fy * fy * (3 - 2 * fy);
  auto v = [&](int a, int b) { return (MiniHash(a, b, seed) & 0xffff) / 65535.0; };
  const double top = v(ix, iy) * (1 - sx) + v(ix + 1, iy) * sx;
  const double bottom = v(ix, iy + 1) * (1 - sx) + v(ix + 1, iy + 1) * sx;
  return top * (1 - sy) + bottom * sy;
}

// Texture of a surface point (2D surface coordinates in metres, face id).
inline Eigen::Vector3d MiniTexture(double u, double v, int face) {
  double g = 0, amp = 1, norm = 0, freq = 1.5;
  for (int o = 0; o < 6; ++o) {
    g += amp * MiniValueNoise(u * freq, v * freq, 17u * face + o);
    norm += amp;
    amp *= 0.6;
    freq *= 2.0;
  }
  g /= norm;
  const double c = std::clamp(0.5 + 2.2 * (g - 0.5), 0.0, 1.0);
  const Eigen::Vector3d tint(0.6 + 0.4 * ((face * 37) % 5) / 4.0, 0.6 + 0.4 * ((face * 11) % 3) / 2.0, 0.8);
  return 255.0 * c * tint;
}

// Nearest hit along a ray from `origin` (world) in direction `dir`: returns the
// distance t (dir need not be unit) and fills the colour; +inf when none.
inline double MiniTrace(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, Eigen::Vector3d* color) {
  const Eigen::Vector3d room_lo(-4, -3, 0), room_hi(4, 3, 3);
  const Eigen::Vector3d box_lo(0.8, -0.4, 0), box_hi(1.6, 0.4, 0.8);
  double best = std::numeric_limits<double>::infinity();
  int best_axis = -1, best_face = 0;
  // Kiosk box (outside hits).
  {
    double t0 = 0, t1 = std::numeric_limits<double>::infinity();
    int axis = -1;
    bool hit = true;
    for (int a = 0; a < 3 && hit; ++a) {
      if (std::abs(dir[a]) < 1e-12) {
        if (origin[a] < box_lo[a] || origin[a] > box_hi[a]) hit = false;
        continue;
      }
      double ta = (box_lo[a] - origin[a]) / dir[a], tb = (box_hi[a] - origin[a]) / dir[a];
      if (ta > tb) std::swap(ta, tb);
      if (ta > t0) {
        t0 = ta;
        axis = a;
      }
      t1 = std::min(t1, tb);
      if (t0 > t1) hit = false;
    }
    if (hit && axis >= 0 && t0 > 1e-6) {
      best = t0;
      best_axis = axis;
      best_face = 10 + axis * 2 + (dir[axis] > 0 ? 0 : 1);
    }
  }
  // Room walls (inside hits: the exit of the slab).
  for (int a = 0; a < 3; ++a) {
    if (std::abs(dir[a]) < 1e-12) continue;
    const double plane = dir[a] > 0 ? room_hi[a] : room_lo[a];
    const double t = (plane - origin[a]) / dir[a];
    if (t > 1e-6 && t < best) {
      best = t;
      best_axis = a;
      best_face = a * 2 + (dir[a] > 0 ? 0 : 1);
    }
  }
  if (best_axis < 0) return std::numeric_limits<double>::infinity();
  const Eigen::Vector3d p = origin + best * dir;
  const int u_axis = best_axis == 0 ? 1 : 0, v_axis = best_axis == 2 ? 1 : 2;
  *color = MiniTexture(p[u_axis], p[v_axis], best_face);
  return best;
}

// Renders BGR (2x2 supersampled) and exact z-depth at the pixel centres.
inline void RenderMini(const Camera& camera, const Rigid3d& cam_from_world, cv::Mat* bgr, cv::Mat* depth) {
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  const Eigen::Vector3d origin = world_from_cam.translation;
  const Eigen::Matrix3d R = world_from_cam.RotationMatrix();
  bgr->create(camera.height, camera.width, CV_8UC3);
  depth->create(camera.height, camera.width, CV_32F);
  for (int y = 0; y < camera.height; ++y)
    for (int x = 0; x < camera.width; ++x) {
      Eigen::Vector3d acc = Eigen::Vector3d::Zero(), color;
      for (int s = 0; s < 4; ++s) {
        const Eigen::Vector2d px(x + (s % 2 ? 0.25 : -0.25), y + (s / 2 ? 0.25 : -0.25));
        MiniTrace(origin, R * camera.CamFromImg(px), &color);
        acc += color;
      }
      acc /= 4.0;
      bgr->at<cv::Vec3b>(y, x) = cv::Vec3b(cv::saturate_cast<uint8_t>(acc.z()), cv::saturate_cast<uint8_t>(acc.y()),
                                            cv::saturate_cast<uint8_t>(acc.x()));
      // CamFromImg gives (x, y, 1): the ray parameter is the z-depth.
      const double t = MiniTrace(origin, R * camera.CamFromImg(Eigen::Vector2d(x, y)), &color);
      depth->at<float>(y, x) = std::isfinite(t) ? static_cast<float>(t) : 0.f;
    }
}

// Camera at `center` looking along yaw (from +x towards +y) and pitch (up > 0).
inline Rigid3d MiniLookPose(const Eigen::Vector3d& center, double yaw_deg, double pitch_deg) {
  const double yaw = yaw_deg * M_PI / 180, pitch = pitch_deg * M_PI / 180;
  const Eigen::Vector3d forward(std::cos(yaw) * std::cos(pitch), std::sin(yaw) * std::cos(pitch), std::sin(pitch));
  const Eigen::Vector3d right = forward.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d down = forward.cross(right);
  Eigen::Matrix3d world_from_cam_r;
  world_from_cam_r << right, down, forward;
  return Rigid3d::FromMatrix(world_from_cam_r, center).Inverse();
}

inline Camera MiniCamera(bool distorted) {
  if (!distorted) return Camera::Pinhole(320, 240, 260, 260, 159.5, 119.5);
  return Camera::FromModel("OPENCV", 320, 240, {260, 262, 161.0, 118.0, -0.08, 0.02, 0.001, -0.0005});
}

// A slow mapping walk: 25 cm steps, heading turning 7 degrees per frame. Non-integer
// `t` gives the poses in between (the query protocol of a recording whose every
// other frame is held out, as `dnd import tum --query-every` does).
inline Rigid3d MiniWalkPose(double t) {
  return MiniLookPose(Eigen::Vector3d(-2.0 + 0.25 * t, -1.5 + 0.08 * t, 1.4 + 0.02 * std::sin(t)), 15.0 + 7.0 * t,
                      -6.0 + 0.5 * std::cos(2 * t));
}

inline std::vector<Rigid3d> MiniMappingPoses(int n) {
  std::vector<Rigid3d> poses;
  for (int i = 0; i < n; ++i) poses.push_back(MiniWalkPose(i));
  return poses;
}

// Query poses half-way between mapping poses 2k and 2k + 1.
inline std::vector<Rigid3d> MiniQueryPoses(int n) {
  std::vector<Rigid3d> poses;
  for (int i = 0; i < n; ++i) poses.push_back(MiniWalkPose(2 * i + 0.5));
  return poses;
}

// Writes the scene as a mapping kapture at `root` (images PNG, optional depth,
// optional trajectories).
inline void WriteMiniKapture(const fs::path& root, const Camera& camera, const std::vector<Rigid3d>& poses,
                             bool with_depth, bool with_poses = true) {
  Kapture k;
  k.sensors["cam0"] = KaptureSensor{"cam0", "mini", "camera", camera};
  if (with_depth) k.sensors["cam0_depth"] = KaptureSensor{"cam0_depth", "mini depth", "depth", camera};
  for (size_t i = 0; i < poses.size(); ++i) {
    const int64_t ts = static_cast<int64_t>(i) * 100000;
    const std::string image = fmt::format("cam0/{:04d}.png", i);
    k.records_camera.push_back({ts, "cam0", image});
    if (with_poses) k.trajectories[{ts, "cam0"}] = poses[i];
    cv::Mat bgr, depth;
    RenderMini(camera, poses[i], &bgr, &depth);
    WriteImage((RecordsDataDir(root) / image).string(), bgr);
    if (with_depth) {
      const std::string d = DepthPathForImage(image);
      k.records_depth.push_back({ts, "cam0_depth", d});
      WriteKaptureDepth((RecordsDataDir(root) / d).string(), depth);
    }
  }
  WriteKapture(root, k);
}

// Minimal sparse prior for tests (the depth stage owns the real one): each map
// point stands for a surface patch of `patch_m` metres, splatted as a disk into a
// z-buffer; a point is kept at its own pixel only when no nearer splat covers it,
// which removes points seen through the gaps of a sparse foreground surface.
// Returns CV_32F depth, 0 = none.
inline cv::Mat ProjectPoints(const std::vector<Eigen::Vector3f>& points, const Camera& camera,
                             const Rigid3d& cam_from_world, double patch_m = 0.03) {
  cv::Mat zbuf(camera.height, camera.width, CV_32F, cv::Scalar(0));
  struct Hit {
    int x, y;
    float z;
  };
  std::vector<Hit> hits;
  for (const Eigen::Vector3f& p : points) {
    const Eigen::Vector3d pc = cam_from_world * p.cast<double>();
    if (pc.z() < 0.1) continue;
    const Eigen::Vector2d uv = camera.ImgFromCam(pc);
    const int x = static_cast<int>(std::lround(uv.x())), y = static_cast<int>(std::lround(uv.y()));
    if (x < 0 || y < 0 || x >= camera.width || y >= camera.height) continue;
    const float z = static_cast<float>(pc.z());
    hits.push_back({x, y, z});
    const int r = std::max(1, static_cast<int>(camera.FocalX() * patch_m / pc.z()));
    for (int yy = std::max(0, y - r); yy <= std::min(camera.height - 1, y + r); ++yy)
      for (int xx = std::max(0, x - r); xx <= std::min(camera.width - 1, x + r); ++xx) {
        if ((xx - x) * (xx - x) + (yy - y) * (yy - y) > r * r) continue;
        float& d = zbuf.at<float>(yy, xx);
        if (d == 0 || z < d) d = z;
      }
  }
  cv::Mat depth(camera.height, camera.width, CV_32F, cv::Scalar(0));
  for (const Hit& h : hits) {
    if (h.z > 1.05f * zbuf.at<float>(h.y, h.x)) continue;  // behind a nearer surface
    float& d = depth.at<float>(h.y, h.x);
    if (d == 0 || h.z < d) d = h.z;
  }
  return depth;
}

struct DepthAgreement {
  double abs_rel = 0;
  int pixels = 0;
};

// AbsRel of `pred` against `gt` over pixels where both are valid.
inline DepthAgreement CompareDepth(const cv::Mat& pred, const cv::Mat& gt) {
  DepthAgreement a;
  double sum = 0;
  for (int y = 0; y < gt.rows; ++y)
    for (int x = 0; x < gt.cols; ++x) {
      const float g = gt.at<float>(y, x), p = pred.at<float>(y, x);
      if (g > 0.1f && p > 0) {
        sum += std::abs(p - g) / g;
        ++a.pixels;
      }
    }
  a.abs_rel = a.pixels ? sum / a.pixels : 1.0;
  if (std::getenv("DND_TEST_VERBOSE")) {
    int big = 0, nearer = 0;
    for (int y = 0; y < gt.rows; ++y)
      for (int x = 0; x < gt.cols; ++x) {
        const float g = gt.at<float>(y, x), p = pred.at<float>(y, x);
        if (g > 0.1f && p > 0 && std::abs(p - g) > 0.1 * g) {
          ++big;
          if (p < g) ++nearer;
          if (big <= 6) std::printf("    (%d,%d) gt %.3f pred %.3f\n", x, y, g, p);
        }
      }
    std::printf("  %d pixels, %d off by >10%% (%d nearer than GT)\n", a.pixels, big, nearer);
  }
  return a;
}

inline std::vector<Eigen::Vector3f> PointsOf(const MapBundle& map) {
  std::vector<Eigen::Vector3f> out;
  for (const MapPoint& p : map.points) out.push_back(p.point_in_world);
  return out;
}

}  // namespace dnd::test
