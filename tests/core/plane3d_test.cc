// Plane3d (core/plane3d.h): the least-squares fit on noisy points of a known plane,
// the transform between frames both ways, a ray meeting a plane at a known point,
// and the manifest's JSON both ways.
#include "core/plane3d.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "core/error.h"

namespace dnd {
namespace {

// A tilted plane: normal (1, 2, 5) / |.|, 3 m from the origin on the normal's side
// opposite the origin (n . x - 3 = 0).
const Eigen::Vector3d kNormal = Eigen::Vector3d(1, 2, 5).normalized();
constexpr double kDistance = 3.0;

Rigid3d SomePose() {
  return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.9, Eigen::Vector3d(-2, 1, 3).normalized())),
                 Eigen::Vector3d(1.5, -0.4, 2.2));
}

TEST(Plane3d, FitRecoversANoisyPlane) {
  // 2,000 points over 8 x 8 m of the plane, 1 cm Gaussian noise along its normal.
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> along(-4, 4);
  std::normal_distribution<double> noise(0, 0.01);
  const Eigen::Vector3d u = kNormal.unitOrthogonal(), v = kNormal.cross(u);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 2000; ++i)
    points.push_back(kDistance * kNormal + along(rng) * u + along(rng) * v + noise(rng) * kNormal);
  const std::optional<PlaneFit> fit = FitPlane(points);
  ASSERT_TRUE(fit);
  const Plane3d plane = fit->plane.OrientedTowards(kNormal);
  EXPECT_LT(std::acos(std::min(1.0, plane.normal().dot(kNormal))), 0.1 * M_PI / 180);  // within 0.1 deg
  EXPECT_NEAR(plane.offset(), -kDistance, 2e-3);
  EXPECT_NEAR(plane.normal().norm(), 1.0, 1e-12);
  // The spread along the normal is the noise's: 2,000 x (1 cm)^2.
  EXPECT_NEAR(fit->scatter_eigenvalues[0], 2000 * 1e-4, 0.2 * 2000 * 1e-4);
  EXPECT_TRUE(fit->IsFlat(0.01));
  for (const Eigen::Vector3d& p : {points[0], points[1000]}) EXPECT_LT(std::abs(plane.SignedDistance(p)), 0.05);
}

TEST(Plane3d, FitRefusesTooFewPointsAndABlobIsNotFlat) {
  EXPECT_FALSE(FitPlane({}));
  EXPECT_FALSE(FitPlane({{0, 0, 0}, {1, 0, 0}}));
  EXPECT_FALSE(FitPlane({{0, 0, 0}, {1, 0, 0}, {0, std::nan(""), 0}}));
  // The 8 corners of a cube spread alike along every axis.
  std::vector<Eigen::Vector3d> cube;
  for (int i = 0; i < 8; ++i) cube.emplace_back(i & 1, (i >> 1) & 1, (i >> 2) & 1);
  const std::optional<PlaneFit> blob = FitPlane(cube);
  ASSERT_TRUE(blob);
  EXPECT_FALSE(blob->IsFlat(0.1));
  EXPECT_NEAR(blob->scatter_eigenvalues[0], 2.0, 1e-12);  // 8 x (1/2)^2 along each axis
  EXPECT_TRUE((blob->centroid - Eigen::Vector3d(0.5, 0.5, 0.5)).norm() < 1e-15);
}

TEST(Plane3d, ConstructionNormalisesAndRefusesNoNormal) {
  const Plane3d plane(Eigen::Vector3d(0, 0, 2), -1);  // 2 z - 1 = 0: z = 0.5
  EXPECT_NEAR(plane.normal().z(), 1.0, 1e-15);
  EXPECT_NEAR(plane.offset(), -0.5, 1e-15);
  EXPECT_NEAR(plane.SignedDistance({7, -3, 2.0}), 1.5, 1e-12);
  EXPECT_NEAR(plane.Flipped().SignedDistance({7, -3, 2.0}), -1.5, 1e-12);
  EXPECT_THROW(Plane3d(Eigen::Vector3d::Zero(), 1.0), InputError);
  EXPECT_THROW(Plane3d(Eigen::Vector3d(0, 0, 1), std::nan("")), InputError);
  const Plane3d through = Plane3d::ThroughPoint({0, 3, 0}, {1, 2, 3});  // y = 2
  EXPECT_NEAR(through.offset(), -2.0, 1e-15);
}

TEST(Plane3d, TransformRoundTripKeepsEveryPointsDistance) {
  const Plane3d plane_in_world(kNormal, -kDistance);
  const Rigid3d cam_from_world = SomePose();
  const Plane3d plane_in_cam = cam_from_world * plane_in_world;
  // A point's signed distance is the same in either frame.
  for (const Eigen::Vector3d& point_in_world : {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(4, -1, 2.5)})
    EXPECT_NEAR(plane_in_cam.SignedDistance(cam_from_world * point_in_world),
                plane_in_world.SignedDistance(point_in_world), 1e-12);
  const Plane3d back = cam_from_world.Inverse() * plane_in_cam;
  EXPECT_LT((back.Coefficients() - plane_in_world.Coefficients()).norm(), 1e-12);
  // The world origin is 3 m below the plane; the camera centre's distance is the
  // plane's offset in the camera.
  EXPECT_NEAR(plane_in_cam.offset(), plane_in_world.SignedDistance(CameraCenterInWorld(cam_from_world)), 1e-12);
}

TEST(Plane3d, RayMeetsThePlaneAtAKnownPoint) {
  const Plane3d ceiling(Eigen::Vector3d(0, 0, -1), 3.0);  // z = 3, normal down
  // From (0, 0, 1) along (1, 0, 1): 2 m up, so at s = 2, the point (2, 0, 3).
  const std::optional<double> s = ceiling.IntersectRay({0, 0, 1}, {1, 0, 1});
  ASSERT_TRUE(s);
  EXPECT_NEAR(*s, 2.0, 1e-12);
  // Along a camera ray (x, y, 1) the parameter is the z-depth.
  const Plane3d wall(Eigen::Vector3d(0, 0, -1), 4.0);  // z = 4 in a camera frame
  EXPECT_NEAR(*wall.IntersectRay(Eigen::Vector3d::Zero(), {0.3, -0.2, 1.0}), 4.0, 1e-12);
  EXPECT_FALSE(ceiling.IntersectRay({0, 0, 1}, {1, 0, 0}));   // parallel
  EXPECT_FALSE(ceiling.IntersectRay({0, 0, 1}, {0, 0, -1}));  // the plane lies behind
}

TEST(Plane3d, JsonRoundTripAndMalformedEntries) {
  const Plane3d plane(kNormal, -kDistance);
  const nlohmann::json info = {{"floor_plane", PlaneToJson(plane)}};
  const std::optional<Plane3d> read = PlaneFromJson(info, "floor_plane");
  ASSERT_TRUE(read);
  EXPECT_EQ(read->Coefficients(), plane.Coefficients());  // bit for bit
  EXPECT_FALSE(PlaneFromJson(info, "ceiling_plane"));
  const std::optional<Plane3d> scaled = PlaneFromJson({{"p", {0, 0, 2, -1}}}, "p");
  ASSERT_TRUE(scaled);
  EXPECT_NEAR(scaled->offset(), -0.5, 1e-15);
  EXPECT_THROW(PlaneFromJson({{"p", {0, 1}}}, "p"), InputError);
  EXPECT_THROW(PlaneFromJson({{"p", {0, 0, 0, 1}}}, "p"), InputError);
  EXPECT_THROW(PlaneFromJson({{"p", {0, "up", 1, 1}}}, "p"), InputError);
}

}  // namespace
}  // namespace dnd
