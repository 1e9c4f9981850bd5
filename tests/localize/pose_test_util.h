#pragma once
// Synthetic 2D-3D correspondences with a known pose, for the solver tests.
#include <random>
#include <vector>

#include <Eigen/Geometry>

#include "core/camera.h"
#include "core/rigid3.h"

namespace dnd::test {

inline Rigid3d RandomPose(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  q.normalize();
  return Rigid3d(q, Eigen::Vector3d(u(rng), u(rng), u(rng)));
}

struct Correspondences {
  std::vector<Eigen::Vector2d> pixels;
  std::vector<Eigen::Vector3d> points_in_world;
  std::vector<bool> is_inlier;
};

// `count` points visible in `camera` at depths [min_depth, max_depth] m; a fraction
// `outlier_ratio` get a random pixel instead; inliers get Gaussian pixel noise `noise_px`.
inline Correspondences MakeCorrespondences(const Camera& camera, const Rigid3d& cam_from_world, int count,
                                           double outlier_ratio, double noise_px, std::mt19937_64& rng,
                                           double min_depth = 2.0, double max_depth = 8.0) {
  std::uniform_real_distribution<double> ux(20.0, camera.width - 20.0), uy(20.0, camera.height - 20.0);
  std::uniform_real_distribution<double> depth(min_depth, max_depth), unit(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, noise_px);
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  Correspondences c;
  for (int i = 0; i < count; ++i) {
    const Eigen::Vector2d pixel(ux(rng), uy(rng));
    const Eigen::Vector3d point_in_cam = camera.CamFromImg(pixel) * depth(rng);
    c.points_in_world.push_back(world_from_cam * point_in_cam);
    const bool inlier = unit(rng) >= outlier_ratio;
    c.is_inlier.push_back(inlier);
    if (inlier) {
      c.pixels.push_back(camera.ImgFromCam(point_in_cam) + Eigen::Vector2d(noise(rng), noise(rng)));
    } else {
      c.pixels.emplace_back(ux(rng), uy(rng));
    }
  }
  return c;
}

}  // namespace dnd::test
