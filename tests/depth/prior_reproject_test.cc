// ReprojectMap against analytic answers: points on known planes at known poses.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "depth/reproject_map.h"

namespace dnd {
namespace {

Rigid3d SomePose() {
  // An arbitrary but fixed cam_from_world.
  const Eigen::Quaterniond q(Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.2, 1.0, -0.4).normalized()));
  return Rigid3d(q, Eigen::Vector3d(0.5, -0.2, 1.3));
}

// Map whose points, in the camera frame of `cam_from_world`, lie on the plane
// z = z0 + slope * x over a grid.
MapBundle PlaneMap(const Rigid3d& cam_from_world, double z0, double slope, double step) {
  MapBundle map;
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  for (double xn = -0.8; xn <= 0.8; xn += step)
    for (double yn = -0.6; yn <= 0.6; yn += step) {
      // Point on the ray (xn, yn, 1) and on the plane: z = z0 / (1 - slope * xn).
      const double z = z0 / (1 - slope * xn);
      MapPoint p;
      p.point_in_world = (world_from_cam * Eigen::Vector3d(xn * z, yn * z, z)).cast<float>();
      p.color << 200, 100, 50;
      map.points.push_back(p);
    }
  return map;
}

double AnalyticPlaneDepth(const Camera& camera, int u, int v, double z0, double slope) {
  const Eigen::Vector3d ray = camera.CamFromImg(Eigen::Vector2d(u, v));
  return z0 / (1 - slope * ray.x());
}

TEST(PriorReproject, TiltedPlaneGivesAnalyticDepth) {
  const Camera camera = Camera::Pinhole(320, 240, 250, 250, 159.5, 119.5);
  const Rigid3d pose = SomePose();
  const MapBundle map = PlaneMap(pose, 3.0, 0.4, 0.004);
  const SparsePrior prior = ReprojectMap(map, camera, pose);
  int valid = 0;
  double max_error = 0;
  for (int v = 0; v < camera.height; ++v)
    for (int u = 0; u < camera.width; ++u) {
      const float d = prior.depth.at<float>(v, u);
      if (d == 0) continue;
      ++valid;
      EXPECT_EQ(prior.mask.at<uint8_t>(v, u), 255);
      max_error = std::max(max_error, std::abs(d - AnalyticPlaneDepth(camera, u, v, 3.0, 0.4)));
    }
  EXPECT_GT(valid, 0.9 * camera.width * camera.height);  // 1 px grid spacing, splat 1: nearly full
  EXPECT_LT(max_error, 0.02);  // a splat moves a depth by at most ~1.5 px along the slope
  EXPECT_GT(prior.num_points, 1000);
  // Colour of the winning point, stored BGR.
  const cv::Vec3b c = prior.color.at<cv::Vec3b>(120, 160);
  EXPECT_EQ(c, cv::Vec3b(50, 100, 200));
}

TEST(PriorReproject, ZBufferKeepsNearest) {
  const Camera camera = Camera::Pinhole(64, 48, 50, 50, 31.5, 23.5);
  MapBundle map;
  for (double z : {2.1, 2.0, 2.05}) {  // same ray, near one in the middle of the list
    MapPoint p;
    p.point_in_world = Eigen::Vector3f(0.f, 0.f, static_cast<float>(z));
    map.points.push_back(p);
  }
  ReprojectOptions options;
  options.splat_radius = 0;
  const SparsePrior prior = ReprojectMap(map, camera, Rigid3d(), options);
  // (0,0,z) projects onto the principal point (31.5, 23.5), rounded to (32, 24).
  EXPECT_FLOAT_EQ(prior.depth.at<float>(24, 32), 2.0f);
  EXPECT_EQ(prior.point_id.at<int>(24, 32), 1);
  EXPECT_EQ(cv::countNonZero(prior.depth), 1);
  EXPECT_EQ(prior.num_points, 1);
}

TEST(PriorReproject, SplatRadiusCoversSquare) {
  const Camera camera = Camera::Pinhole(64, 48, 50, 50, 32, 24);
  MapBundle map;
  MapPoint p;
  p.point_in_world = Eigen::Vector3f(0, 0, 3);
  map.points.push_back(p);
  ReprojectOptions options;
  options.splat_radius = 2;
  const SparsePrior prior = ReprojectMap(map, camera, Rigid3d(), options);
  EXPECT_EQ(cv::countNonZero(prior.depth), 25);
  EXPECT_FLOAT_EQ(prior.depth.at<float>(22, 30), 3.0f);
}

TEST(PriorReproject, PointsSeenThroughSurfacesAreDropped) {
  const Camera camera = Camera::Pinhole(160, 120, 100, 100, 79.5, 59.5);
  MapBundle map;
  // Front surface at 2 m sampled every 3 px; background at 5 m sampled in the gaps.
  for (int v = 0; v < camera.height; ++v)
    for (int u = 0; u < camera.width; ++u) {
      const bool front = u % 3 == 0 && v % 3 == 0;
      const bool back = u % 3 == 1 && v % 3 == 1;
      if (!front && !back) continue;
      const double z = front ? 2.0 : 5.0;
      const Eigen::Vector3d ray = camera.CamFromImg(Eigen::Vector2d(u, v));
      MapPoint p;
      p.point_in_world = (ray * z).cast<float>();
      map.points.push_back(p);
    }
  ReprojectOptions options;
  options.splat_radius = 0;
  SparsePrior prior = ReprojectMap(map, camera, Rigid3d(), options);
  double max_depth = 0;
  cv::minMaxLoc(prior.depth, nullptr, &max_depth);
  EXPECT_LT(max_depth, 2.01);
  EXPECT_GT(cv::countNonZero(prior.depth), 2000);  // the front points are kept

  // Control: without the test the background shows through.
  options.see_through_ratio = 100;
  prior = ReprojectMap(map, camera, Rigid3d(), options);
  cv::minMaxLoc(prior.depth, nullptr, &max_depth);
  EXPECT_GT(max_depth, 4.9);
}

TEST(PriorReproject, DistortedCameraProjectsThroughTheModel) {
  // TUM fr1's FULL_OPENCV calibration.
  const Camera camera = Camera::FromModel("FULL_OPENCV", 640, 480,
                                          {517.3, 516.5, 318.6, 255.3, 0.2624, -0.9531, -0.0054, 0.0026, 1.1633, 0, 0, 0});
  const Rigid3d pose = SomePose();
  const MapBundle map = PlaneMap(pose, 2.5, -0.3, 0.003);
  ReprojectOptions options;
  options.splat_radius = 0;
  const SparsePrior prior = ReprojectMap(map, camera, pose, options);
  int valid = 0;
  double max_pixel_error = 0, max_depth_error = 0;
  for (int v = 0; v < camera.height; ++v)
    for (int u = 0; u < camera.width; ++u) {
      const int id = prior.point_id.at<int>(v, u);
      if (id < 0) continue;
      ++valid;
      const Eigen::Vector3d point_in_cam = pose * map.points[id].point_in_world.cast<double>();
      const Eigen::Vector2d pixel = camera.ImgFromCam(point_in_cam);
      max_pixel_error = std::max({max_pixel_error, std::abs(pixel.x() - u), std::abs(pixel.y() - v)});
      max_depth_error = std::max(max_depth_error,
                                 std::abs(prior.depth.at<float>(v, u) - AnalyticPlaneDepth(camera, u, v, 2.5, -0.3)));
    }
  EXPECT_GT(valid, 10000);
  EXPECT_LE(max_pixel_error, 0.5 + 1e-6);
  EXPECT_LT(max_depth_error, 0.01);
}

TEST(PriorReproject, PointsOutsideTheFieldOfViewDoNotFoldIn) {
  // Strong barrel distortion: 1 + k1 r^2 nearly vanishes at r ~ 1.8, which would
  // map a point far outside the view onto the image centre.
  const Camera camera = Camera::FromModel("OPENCV", 320, 240, {250, 250, 159.5, 119.5, -0.3, 0, 0, 0});
  MapBundle map;
  MapPoint outside;
  outside.point_in_world = Eigen::Vector3f(1.8f * 2, 0, 2);  // normalised x = 1.8
  map.points.push_back(outside);
  const Eigen::Vector2d folded = camera.ImgFromCam(outside.point_in_world.cast<double>());
  ASSERT_TRUE(folded.x() >= 0 && folded.x() < 320);  // the fold is real
  const SparsePrior prior = ReprojectMap(map, camera, Rigid3d());
  EXPECT_EQ(cv::countNonZero(prior.depth), 0);
}

TEST(PriorReproject, DepthRangeAndBehindCamera) {
  const Camera camera = Camera::Pinhole(64, 48, 50, 50, 32, 24);
  MapBundle map;
  for (float z : {-2.f, 0.05f, 60.f}) {
    MapPoint p;
    p.point_in_world = Eigen::Vector3f(0, 0, z);
    map.points.push_back(p);
  }
  EXPECT_EQ(cv::countNonZero(ReprojectMap(map, camera, Rigid3d()).depth), 0);
}

TEST(PriorReproject, DensePointsMarkedAndOptional) {
  const Camera camera = Camera::Pinhole(64, 48, 50, 50, 32, 24);
  MapBundle map;
  DensePoint d;
  d.point_in_world = Eigen::Vector3f(0, 0, 2);
  d.normal = Eigen::Vector3f(0, 0, -1);
  d.color << 1, 2, 3;
  map.dense.push_back(d);
  SparsePrior prior = ReprojectMap(map, camera, Rigid3d());
  EXPECT_EQ(prior.point_id.at<int>(24, 32), -2);
  ReprojectOptions options;
  options.use_dense = false;
  prior = ReprojectMap(map, camera, Rigid3d(), options);
  EXPECT_EQ(cv::countNonZero(prior.depth), 0);
}

TEST(PriorReproject, InvalidOptionsThrow) {
  ReprojectOptions options;
  options.min_depth = 5;
  options.max_depth = 1;
  std::string why;
  EXPECT_FALSE(options.Check(&why));
  EXPECT_FALSE(why.empty());
  EXPECT_THROW(ReprojectMap(MapBundle(), Camera::Pinhole(8, 8, 5, 5, 4, 4), Rigid3d(), options), std::exception);
}

}  // namespace
}  // namespace dnd
