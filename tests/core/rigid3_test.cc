#include "core/rigid3.h"

#include <gtest/gtest.h>

namespace dnd {
namespace {

Rigid3d SomePose() {
  return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized())),
                 Eigen::Vector3d(0.5, -1.2, 2.0));
}

TEST(Rigid3, InverseAndComposition) {
  const Rigid3d a = SomePose();
  const Eigen::Vector3d p(1, 2, 3);
  EXPECT_NEAR((a.Inverse() * (a * p) - p).norm(), 0, 1e-12);
  EXPECT_NEAR(((a * a.Inverse()).translation).norm(), 0, 1e-12);
  const Rigid3d b(Eigen::Quaterniond(Eigen::AngleAxisd(-0.3, Eigen::Vector3d::UnitZ())), Eigen::Vector3d(0, 1, 0));
  EXPECT_NEAR(((a * b) * p - a * (b * p)).norm(), 0, 1e-12);
}

TEST(Rigid3, TumIsWorldFromCamQwLast) {
  // A camera at (1,2,3) in the world, rotated 90 deg about world z.
  const Eigen::Quaterniond world_from_cam_rot(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()));
  const Rigid3d cam_from_world = CamFromWorldFromTum(1, 2, 3, world_from_cam_rot.x(), world_from_cam_rot.y(),
                                                     world_from_cam_rot.z(), world_from_cam_rot.w());
  EXPECT_NEAR((CameraCenterInWorld(cam_from_world) - Eigen::Vector3d(1, 2, 3)).norm(), 0, 1e-12);
  // The camera centre maps to the camera origin.
  EXPECT_NEAR((cam_from_world * Eigen::Vector3d(1, 2, 3)).norm(), 0, 1e-12);
  // Camera x axis points along world y.
  const Eigen::Vector3d x_axis_in_world = cam_from_world.Inverse().rotation * Eigen::Vector3d::UnitX();
  EXPECT_NEAR((x_axis_in_world - Eigen::Vector3d::UnitY()).norm(), 0, 1e-12);
  double tum[7];
  CamFromWorldToTum(cam_from_world, tum);
  EXPECT_NEAR(tum[0], 1, 1e-12);
  EXPECT_NEAR(std::abs(tum[6]), std::abs(world_from_cam_rot.w()), 1e-12);
}

TEST(Rigid3, KaptureIsCamFromWorldQwFirst) {
  const Rigid3d pose = SomePose();
  const Rigid3d back = CamFromWorldFromKapture(pose.rotation.w(), pose.rotation.x(), pose.rotation.y(),
                                               pose.rotation.z(), pose.translation.x(), pose.translation.y(),
                                               pose.translation.z());
  EXPECT_NEAR(RotationErrorDeg(pose, back), 0, 1e-9);
  EXPECT_NEAR(CenterErrorM(pose, back), 0, 1e-12);
  // TUM -> kapture -> TUM.
  double tum[7];
  CamFromWorldToTum(pose, tum);
  const Rigid3d again = CamFromWorldFromTum(tum[0], tum[1], tum[2], tum[3], tum[4], tum[5], tum[6]);
  EXPECT_NEAR(RotationErrorDeg(pose, again), 0, 1e-9);
  EXPECT_NEAR(CenterErrorM(pose, again), 0, 1e-12);
}

TEST(Rigid3, InterpolationSlerpsRotationAndMovesCentreLinearly) {
  const Rigid3d a = CamFromWorldFromTum(0, 0, 0, 0, 0, 0, 1);
  const Eigen::Quaterniond q(Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitY()));
  const Rigid3d b = CamFromWorldFromTum(2, 0, 0, q.x(), q.y(), q.z(), q.w());
  const Rigid3d mid = InterpolatePose(a, b, 0.25);
  EXPECT_NEAR((CameraCenterInWorld(mid) - Eigen::Vector3d(0.5, 0, 0)).norm(), 0, 1e-12);
  EXPECT_NEAR(RotationErrorDeg(mid, a), 0.1 * 180 / M_PI, 1e-9);
  EXPECT_NEAR(RotationErrorDeg(InterpolatePose(a, b, 1.0), b), 0, 1e-9);
}

TEST(Rigid3, PoseErrors) {
  const Rigid3d a = SomePose();
  Rigid3d b = a;
  b.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 180 * 2, Eigen::Vector3d::UnitX())) * a.rotation;
  EXPECT_NEAR(RotationErrorDeg(a, b), 2.0, 1e-9);
}

}  // namespace
}  // namespace dnd
