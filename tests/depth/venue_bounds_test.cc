// The ceiling bound (depth/venue_bounds.h): known answers for a level camera under
// a ceiling, the distorted path, and the cases it must leave alone.
#include <gtest/gtest.h>

#include <cmath>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "core/error.h"
#include "depth/venue_bounds.h"
#include "mapping/floor_plane.h"

namespace dnd {
namespace {

constexpr double kCameraHeight = 1.5, kCeiling = 3.0;

// World z up; the camera at (0, 0, height) looks along +y, level (image y down = -z).
Rigid3d LevelCamera(double height) {
  Eigen::Matrix3d R;
  R << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  return Rigid3d::FromMatrix(R, -R * Eigen::Vector3d(0, 0, height));
}

const Plane3d kCeilingPlane(Eigen::Vector3d(0, 0, -1), kCeiling);  // -z + 3 = 0, normal down

TEST(CeilingBound, RisingRaysStopAtTheCeilingAndTheOthersKeepTheirDepth) {
  const Camera camera = Camera::Pinhole(64, 48, 50, 50, 31.5, 23.5);
  cv::Mat depth(48, 64, CV_32F, cv::Scalar(100.f));
  depth.at<float>(5, 7) = 0;  // no depth stays none
  const int lowered = ClampDepthBelowCeiling(camera, LevelCamera(kCameraHeight), kCeilingPlane, &depth);
  int expected = 0;
  for (int v = 0; v < 48; ++v)
    for (int u = 0; u < 64; ++u) {
      const float z = depth.at<float>(v, u);
      if (v == 5 && u == 7) {
        EXPECT_EQ(z, 0.f);
        continue;
      }
      // Rows above the principal point rise by (cy - v) / fy per metre of depth.
      const double rise = (23.5 - v) / 50.0;
      const double bound = rise > 0 ? (kCeiling - kCameraHeight) / rise : 1e9;
      if (bound < 100) {
        ++expected;
        EXPECT_NEAR(z, bound, 1e-4 * bound) << v << "," << u;
      } else {
        EXPECT_EQ(z, 100.f) << v << "," << u;
      }
    }
  EXPECT_EQ(lowered, expected);
  EXPECT_EQ(expected, 23 * 64 - 1);  // rows 0-22 (row 23 meets it at 150 m), less the empty pixel
}

TEST(CeilingBound, DistortedCameraBoundsMeetTheCeilingThroughTheModel) {
  const Camera camera = Camera::FromModel("OPENCV", 64, 48, {50, 50, 31.5, 23.5, -0.2, 0.05, 0.001, -0.001});
  cv::Mat depth(48, 64, CV_32F, cv::Scalar(100.f));
  const Rigid3d cam_from_world = LevelCamera(kCameraHeight);
  ClampDepthBelowCeiling(camera, cam_from_world, kCeilingPlane, &depth);
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  for (int v = 0; v < 20; v += 3)
    for (int u = 0; u < 64; u += 7) {
      // The point at that depth along the pixel's ray lies on the ceiling.
      const Eigen::Vector3d ray = camera.CamFromImg(Eigen::Vector2d(u, v));
      const Eigen::Vector3d hit = world_from_cam * (ray * depth.at<float>(v, u) / ray.z());
      EXPECT_NEAR(hit.z(), kCeiling, 1e-4) << v << "," << u;
    }
}

TEST(CeilingBound, ACameraAboveTheCeilingAndNearerDepthsAreLeftAlone) {
  const Camera camera = Camera::Pinhole(64, 48, 50, 50, 31.5, 23.5);
  cv::Mat depth(48, 64, CV_32F, cv::Scalar(100.f));
  EXPECT_EQ(ClampDepthBelowCeiling(camera, LevelCamera(kCeiling + 1), kCeilingPlane, &depth), 0);
  EXPECT_EQ(cv::countNonZero(depth != 100.f), 0);
  cv::Mat near(48, 64, CV_32F, cv::Scalar(1.f));  // 1 m: nearer than the ceiling in every row here
  EXPECT_EQ(ClampDepthBelowCeiling(camera, LevelCamera(kCameraHeight), kCeilingPlane, &near), 0);
  cv::Mat wrong(10, 10, CV_32F, cv::Scalar(1.f));
  EXPECT_THROW(ClampDepthBelowCeiling(camera, LevelCamera(kCameraHeight), kCeilingPlane, &wrong), InputError);
}

TEST(CeilingBound, ThePlaneIsReadFromTheMapInfo) {
  EXPECT_FALSE(PlaneFromJson(nlohmann::json::object(), kCeilingPlaneKey));
  const auto plane = PlaneFromJson({{"ceiling_plane", {0.0, 0.0, -2.0, 6.0}}}, kCeilingPlaneKey);
  ASSERT_TRUE(plane);
  EXPECT_TRUE(plane->Coefficients().isApprox(Eigen::Vector4d(0, 0, -1, 3)));
  EXPECT_THROW(PlaneFromJson({{"ceiling_plane", {0.0, 0.0, -1.0}}}, kCeilingPlaneKey), InputError);
  EXPECT_THROW(PlaneFromJson({{"ceiling_plane", "high"}}, kCeilingPlaneKey), InputError);
}

}  // namespace
}  // namespace dnd
