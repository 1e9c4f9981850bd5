// The floor estimate (mapping/floor_plane.h) on clouds whose answer is known: a
// floor under a denser ceiling and a wall, a tilted venue whose up is not +z, and
// the same seed giving the same plane.
#include "mapping/floor_plane.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

namespace dnd {
namespace {

// A 10 x 10 m room in the frame where z is up: 3,000 floor points at z = 0.1, a
// denser ceiling (4,000 at z = 3) and a wall (2,000 at x = 5), each moved by `world_from_room`.
std::vector<Eigen::Vector3d> Room(const Rigid3d& world_from_room) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> xy(-5, 5), z(0, 3);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 3000; ++i) points.push_back(world_from_room * Eigen::Vector3d(xy(rng), xy(rng), 0.1));
  for (int i = 0; i < 4000; ++i) points.push_back(world_from_room * Eigen::Vector3d(xy(rng), xy(rng), 3.0));
  for (int i = 0; i < 2000; ++i) points.push_back(world_from_room * Eigen::Vector3d(5.0, xy(rng), z(rng)));
  return points;
}

TEST(FloorPlane, TheSupportedPlaneWithNothingBelowIsTheFloor) {
  const std::vector<Eigen::Vector3d> points = Room(Rigid3d());
  const std::optional<FloorPlane> floor = EstimateFloorPlane(points, Eigen::Vector3d::UnitZ());
  ASSERT_TRUE(floor);
  // The refit takes in the wall's foot too, which tilts it by a few 1e-5.
  EXPECT_NEAR(floor->plane.normal().z(), 1.0, 1e-6);
  EXPECT_NEAR(floor->plane.offset(), -0.1, 1e-4);
  // And the wall's points within 3 cm of it: 2,000 x 6 cm / 3 m = 40 expected.
  EXPECT_NEAR(floor->num_inliers, 3040, 25);
  // A wall alone gives no floor: its normal is level.
  const std::vector<Eigen::Vector3d> wall(points.begin() + 7000, points.end());
  EXPECT_FALSE(EstimateFloorPlane(wall, Eigen::Vector3d::UnitZ()));
}

TEST(FloorPlane, UpComesFromTheCamerasNotTheWorldsZ) {
  // The room tilted by 30 degrees about x and moved: its floor's normal is its up.
  const Rigid3d world_from_room(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 6, Eigen::Vector3d::UnitX())),
                                Eigen::Vector3d(2, -1, 4));
  const Eigen::Vector3d up = world_from_room.rotation * Eigen::Vector3d::UnitZ();
  // A level camera of the room looking along its +y: image up (-y) is the room's +z.
  Eigen::Matrix3d room_from_cam;
  room_from_cam << 1, 0, 0, 0, 0, 1, 0, -1, 0;
  const Rigid3d world_from_cam = world_from_room * Rigid3d::FromMatrix(room_from_cam, Eigen::Vector3d(0, 0, 1.5));
  const std::optional<Eigen::Vector3d> camera_up = CameraUpDirection({world_from_cam.Inverse()});
  ASSERT_TRUE(camera_up);
  EXPECT_LT((*camera_up - up).norm(), 1e-12);
  const VenuePlanes planes = FitVenuePlanes(Room(world_from_room), {world_from_cam.Inverse()});
  ASSERT_TRUE(planes.floor);
  EXPECT_LT((planes.floor->plane.normal() - up).norm(), 1e-4);
  EXPECT_NEAR(planes.floor->plane.SignedDistance(world_from_room * Eigen::Vector3d(0, 0, 0.1)), 0.0, 1e-4);
  ASSERT_TRUE(planes.ceiling);  // 2.9 m above the floor, above the camera
  EXPECT_NEAR(planes.ceiling->plane.SignedDistance(world_from_room * Eigen::Vector3d(1, 1, 3.0)), 0.0, 0.02);
  // Assuming +z up instead finds no floor within the 15 degree cone.
  EXPECT_FALSE(EstimateFloorPlane(Room(world_from_room), Eigen::Vector3d::UnitZ()));
}

TEST(FloorPlane, TheSameSeedGivesTheSamePlane) {
  // Noisy floor points: the fit depends on which samples won.
  std::vector<Eigen::Vector3d> points = Room(Rigid3d());
  std::mt19937_64 rng(5);
  std::normal_distribution<double> noise(0, 0.01);
  for (Eigen::Vector3d& p : points) p.z() += noise(rng);
  FloorPlaneOptions options;
  options.seed = 17;
  const auto a = EstimateFloorPlane(points, Eigen::Vector3d::UnitZ(), options);
  const auto b = EstimateFloorPlane(points, Eigen::Vector3d::UnitZ(), options);
  ASSERT_TRUE(a && b);
  EXPECT_EQ(a->plane.Coefficients(), b->plane.Coefficients());  // bit for bit
  EXPECT_EQ(a->num_inliers, b->num_inliers);
  EXPECT_NEAR(a->plane.offset(), -0.1, 0.002);
}

}  // namespace
}  // namespace dnd
