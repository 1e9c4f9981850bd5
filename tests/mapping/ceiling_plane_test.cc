// The ceiling estimate (mapping/floor_plane.h) on clouds whose answer is known: a
// hall with walls up to its ceiling, with and without the ceiling mapped, a kiosk
// roof beneath mapped walls, and a camera above the ceiling.
#include <gtest/gtest.h>

#include <optional>
#include <vector>

#include <Eigen/Core>

#include "mapping/floor_plane.h"

namespace dnd {
namespace {

constexpr double kCeiling = 3.0;

// A 10 x 10 m hall: floor z = 0 and four walls up to z = 3 sampled every 5 cm,
// the ceiling (when `with_ceiling`) over a 4 x 4 m part every 10 cm: far and
// plain, it holds a few per cent of the points, as in a real map.
std::vector<Eigen::Vector3d> Hall(bool with_ceiling) {
  std::vector<Eigen::Vector3d> points;
  for (double x = 0; x <= 10; x += 0.05)
    for (double y = 0; y <= 10; y += 0.05) points.emplace_back(x, y, 0);
  for (double s = 0; s <= 10; s += 0.05)
    for (double z = 0; z < kCeiling; z += 0.05) {
      points.emplace_back(s, 0, z);
      points.emplace_back(s, 10, z);
      points.emplace_back(0, s, z);
      points.emplace_back(10, s, z);
    }
  if (with_ceiling)
    for (double x = 3; x <= 7; x += 0.1)
      for (double y = 3; y <= 7; y += 0.1) points.emplace_back(x, y, kCeiling);
  return points;
}

const FloorPlane kFloor{Plane3d(Eigen::Vector3d::UnitZ(), 0.0), 1000};
const std::vector<Eigen::Vector3d> kCameras = {{2, 2, 1.5}, {5, 5, 1.6}, {8, 3, 1.4}};

TEST(CeilingPlane, FoundAtItsHeightOverTheWallsThatReachIt) {
  const std::vector<Eigen::Vector3d> points = Hall(true);
  const std::optional<FloorPlane> ceiling = EstimateCeilingPlane(points, kFloor, kCameras);
  ASSERT_TRUE(ceiling);
  EXPECT_NEAR(ceiling->plane.normal().z(), -1.0, 1e-9);  // pointing down, into the hall
  EXPECT_NEAR(ceiling->plane.offset(), kCeiling, 0.01);  // -z + 3 = 0
  EXPECT_GT(ceiling->num_inliers, 41 * 41);
  // Every camera is beneath it.
  for (const Eigen::Vector3d& c : kCameras) EXPECT_GT(ceiling->plane.SignedDistance(c), 1.0);
}

TEST(CeilingPlane, WallsAloneMakeNoCeiling) {
  EXPECT_FALSE(EstimateCeilingPlane(Hall(false), kFloor, kCameras));
}

TEST(CeilingPlane, AKioskRoofBeneathMappedWallsIsNoCeiling) {
  std::vector<Eigen::Vector3d> points = Hall(false);
  for (double x = 4; x <= 6; x += 0.02)
    for (double y = 4; y <= 6; y += 0.02) points.emplace_back(x, y, 2.4);
  EXPECT_FALSE(EstimateCeilingPlane(points, kFloor, kCameras));
  // Without walls above it, the same roof would pass for one; the height limit then
  // refuses a desk, which cameras look over.
  std::vector<Eigen::Vector3d> desk;
  for (double x = 0; x <= 10; x += 0.05)
    for (double y = 0; y <= 10; y += 0.05) desk.emplace_back(x, y, 0);
  for (double x = 4; x <= 6; x += 0.02)
    for (double y = 4; y <= 6; y += 0.02) desk.emplace_back(x, y, 0.8);
  EXPECT_FALSE(EstimateCeilingPlane(desk, kFloor, kCameras));
}

TEST(CeilingPlane, ACameraAboveItRefusesIt) {
  std::vector<Eigen::Vector3d> cameras = kCameras;
  cameras.emplace_back(5, 5, kCeiling + 0.5);
  EXPECT_FALSE(EstimateCeilingPlane(Hall(true), kFloor, cameras));
}

}  // namespace
}  // namespace dnd
