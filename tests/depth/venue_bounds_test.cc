// The ceiling and floor bounds (depth/venue_bounds.h): known answers for a level
// camera under a ceiling and over a floor, the distorted path, the floor's support
// (holes where the map shows none, or shows points below it), and the cases they
// must leave alone.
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
  // The rays a caller computed once give the same depth.
  cv::Mat again(48, 64, CV_32F, cv::Scalar(100.f));
  ClampDepthBelowCeiling(camera, cam_from_world, kCeilingPlane, &again, PixelRays(camera));
  EXPECT_EQ(cv::countNonZero(again != depth), 0);
  EXPECT_THROW(ClampDepthBelowCeiling(camera, cam_from_world, kCeilingPlane, &again, cv::Mat(10, 10, CV_32FC2)),
               InputError);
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

const Plane3d kFloorPlane(Eigen::Vector3d(0, 0, 1), 0.0);  // z = 0, normal up

// Map points on the floor every 0.1 m over x in [x0, x1), y in [y0, y1).
std::vector<Eigen::Vector3f> FloorPoints(double x0, double x1, double y0, double y1, double z = 0.0) {
  std::vector<Eigen::Vector3f> points;
  for (double x = x0; x < x1; x += 0.1)
    for (double y = y0; y < y1; y += 0.1) points.emplace_back(x, y, z);
  return points;
}

TEST(FloorBound, FallingRaysStopAtTheMappedFloorAndTheOthersKeepTheirDepth) {
  const Camera camera = Camera::Pinhole(64, 48, 50, 50, 31.5, 23.5);
  // Floor mapped from 1 m to 6 m ahead, 4 m to either side.
  const FloorSupport support = FloorSupport::FromPoints(kFloorPlane, FloorPoints(-4, 4, 1, 6));
  ASSERT_GT(support.NumCells(), 0u);
  cv::Mat depth(48, 64, CV_32F, cv::Scalar(100.f));
  depth.at<float>(40, 7) = 0;  // no depth stays none
  const Rigid3d cam_from_world = LevelCamera(kCameraHeight);
  const int lowered = ClampDepthAboveFloor(camera, cam_from_world, support, &depth);
  int expected = 0;
  for (int v = 0; v < 48; ++v)
    for (int u = 0; u < 64; ++u) {
      const float z = depth.at<float>(v, u);
      if (v == 40 && u == 7) {
        EXPECT_EQ(z, 0.f);
        continue;
      }
      // Rows below the principal point fall by (v - cy) / fy per metre of depth; the
      // floor is met at y = z (the camera looks along +y), x = z (u - cx) / fx.
      const double fall = (v - 23.5) / 50.0;
      const double bound = fall > 0 ? kCameraHeight / fall : 1e9;
      const double x = bound * (u - 31.5) / 50.0;
      // Inside the mapped floor with the one-cell growth (0.5 m): y in [0.5, 6.5),
      // |x| < 4.5; a pixel within 5 cm of that border may fall on either side.
      if (bound > 0.55 && bound < 6.45 && std::abs(x) < 4.45) {
        ++expected;
        EXPECT_NEAR(z, bound, 1e-4 * bound) << v << "," << u;
      } else if (bound < 0.45 || bound > 6.55 || std::abs(x) > 4.55) {
        EXPECT_EQ(z, 100.f) << v << "," << u;
      }
    }
  EXPECT_GT(expected, 10 * 64);
  EXPECT_GE(lowered, expected);
  EXPECT_LE(lowered, expected + 2 * 64);  // the border pixels
}

TEST(FloorBound, NoBoundWherePointsLieBelowThePlaneOrNoFloorIsMapped) {
  const Camera camera = Camera::Pinhole(64, 48, 50, 50, 31.5, 23.5);
  // A platform: floor from 1 to 6 m ahead on the left (x < 0); on the right the
  // tracks, 1 m below it, mapped too.
  std::vector<Eigen::Vector3f> points = FloorPoints(-4, 0, 1, 6);
  for (const Eigen::Vector3f& p : FloorPoints(0.5, 4, 1, 6, -1.0)) points.push_back(p);
  // A few points at floor height over the tracks (a rail's top, noise) do not make it floor.
  for (double y = 1; y < 6; y += 0.5) points.emplace_back(2.0f, static_cast<float>(y), 0.0f);
  const FloorSupport support = FloorSupport::FromPoints(kFloorPlane, points);
  EXPECT_TRUE(support.Contains({-2, 3, 0}));
  EXPECT_FALSE(support.Contains({2, 3, 0}));   // over the tracks
  EXPECT_FALSE(support.Contains({-2, 9, 0}));  // beyond the mapped floor
  cv::Mat depth(48, 64, CV_32F, cv::Scalar(100.f));
  const Rigid3d cam_from_world = LevelCamera(kCameraHeight);
  ClampDepthAboveFloor(camera, cam_from_world, support, &depth);
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  int left = 0;
  for (int v = 30; v < 48; ++v)
    for (int u = 0; u < 64; ++u) {
      const double z = depth.at<float>(v, u);
      const Eigen::Vector3d ray((u - 31.5) / 50.0, (v - 23.5) / 50.0, 1.0);
      const Eigen::Vector3d hit = world_from_cam * (ray * (kCameraHeight / ray.y()));
      if (hit.x() > 0.6) EXPECT_EQ(z, 100.f) << v << "," << u;  // the tracks are seen, not bounded
      if (hit.x() < -0.6 && hit.y() > 1.0 && hit.y() < 6.0) {
        ++left;
        EXPECT_NEAR(z, hit.y(), 1e-4 * hit.y()) << v << "," << u;
      }
    }
  EXPECT_GT(left, 100);
  // No map points on the floor at all: nothing is bounded.
  cv::Mat free(48, 64, CV_32F, cv::Scalar(100.f));
  EXPECT_EQ(ClampDepthAboveFloor(camera, cam_from_world, FloorSupport::FromPoints(kFloorPlane, {}), &free), 0);
  EXPECT_EQ(ClampDepthAboveFloor(camera, cam_from_world, FloorSupport(), &free), 0);
}

TEST(FloorBound, FloorCellsKilometresApartAreStillLookedUp) {
  // Two stray points on the plane 5 km away make a bounding box too large for a
  // bitmap; the cells are looked up by key instead, with the same answers.
  std::vector<Eigen::Vector3f> points = FloorPoints(-4, 4, 1, 6);
  points.emplace_back(5000.1f, 5000.1f, 0.0f);  // one 0.5 m cell
  points.emplace_back(5000.2f, 5000.2f, 0.0f);
  const FloorSupport far = FloorSupport::FromPoints(kFloorPlane, points);
  const FloorSupport near = FloorSupport::FromPoints(kFloorPlane, FloorPoints(-4, 4, 1, 6));
  EXPECT_EQ(far.NumCells(), near.NumCells() + 9);  // one cell grown by one on each side
  EXPECT_TRUE(far.Contains({5000.15, 5000.15, 0}));
  EXPECT_FALSE(far.Contains({2500, 2500, 0}));
  for (double x = -5; x <= 5; x += 0.37)
    for (double y = -1; y <= 8; y += 0.41) EXPECT_EQ(far.Contains({x, y, 0}), near.Contains({x, y, 0})) << x << "," << y;
}

TEST(FloorBound, ACameraBelowTheFloorNearerDepthsAndBadInputAreLeftAlone) {
  const Camera camera = Camera::Pinhole(64, 48, 50, 50, 31.5, 23.5);
  const FloorSupport support = FloorSupport::FromPoints(kFloorPlane, FloorPoints(-4, 4, 1, 6));
  cv::Mat depth(48, 64, CV_32F, cv::Scalar(100.f));
  EXPECT_EQ(ClampDepthAboveFloor(camera, LevelCamera(-0.5), support, &depth), 0);
  EXPECT_EQ(cv::countNonZero(depth != 100.f), 0);
  cv::Mat near(48, 64, CV_32F, cv::Scalar(0.4f));  // nearer than the floor in every row
  EXPECT_EQ(ClampDepthAboveFloor(camera, LevelCamera(kCameraHeight), support, &near), 0);
  // Row 47 falls 0.47 m per metre and meets the floor at 3.19 m, over mapped floor.
  // Depth that ends 5 cm below it is within the plane's tolerance (0.1 m); 15 cm below is not.
  const double fall = (47 - 23.5) / 50.0;
  cv::Mat shallow(48, 64, CV_32F, cv::Scalar(0.f)), deep(48, 64, CV_32F, cv::Scalar(0.f));
  shallow.at<float>(47, 32) = static_cast<float>((kCameraHeight + 0.05) / fall);
  deep.at<float>(47, 32) = static_cast<float>((kCameraHeight + 0.15) / fall);
  EXPECT_EQ(ClampDepthAboveFloor(camera, LevelCamera(kCameraHeight), support, &shallow), 0);
  EXPECT_EQ(ClampDepthAboveFloor(camera, LevelCamera(kCameraHeight), support, &deep), 1);
  EXPECT_NEAR(deep.at<float>(47, 32), kCameraHeight / fall, 1e-4);
  cv::Mat wrong(10, 10, CV_32F, cv::Scalar(1.f));
  EXPECT_THROW(ClampDepthAboveFloor(camera, LevelCamera(kCameraHeight), support, &wrong), InputError);
  FloorSupportOptions bad;
  bad.cell_m = 0;
  EXPECT_THROW(FloorSupport::FromPoints(kFloorPlane, {}, bad), InputError);
  bad = FloorSupportOptions();
  bad.hole_below_m = 0.01;  // not below the on-plane band
  EXPECT_THROW(FloorSupport::FromPoints(kFloorPlane, {}, bad), InputError);
  bad = FloorSupportOptions();
  bad.tolerance_m = -0.1;
  EXPECT_THROW(FloorSupport::FromPoints(kFloorPlane, {}, bad), InputError);
}

}  // namespace
}  // namespace dnd
