#include "core/rigid3.h"

#include <algorithm>
#include <cmath>

namespace dnd {

Rigid3d Rigid3d::Inverse() const {
  const Eigen::Quaterniond inv = rotation.conjugate();
  return Rigid3d(inv, -(inv * translation));
}

Eigen::Matrix<double, 3, 4> Rigid3d::ToMatrix3x4() const {
  Eigen::Matrix<double, 3, 4> m;
  m.leftCols<3>() = RotationMatrix();
  m.col(3) = translation;
  return m;
}

Eigen::Matrix4d Rigid3d::ToMatrix4() const {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topRows<3>() = ToMatrix3x4();
  return m;
}

Rigid3d Rigid3d::FromMatrix(const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
  return Rigid3d(Eigen::Quaterniond(R), t);
}

Rigid3d Rigid3d::operator*(const Rigid3d& other) const {
  return Rigid3d(rotation * other.rotation, rotation * other.translation + translation);
}

Eigen::Vector3d CameraCenterInWorld(const Rigid3d& cam_from_world) {
  return cam_from_world.Inverse().translation;
}

Rigid3d CamFromWorldFromKapture(double qw, double qx, double qy, double qz, double tx, double ty, double tz) {
  return Rigid3d(Eigen::Quaterniond(qw, qx, qy, qz), Eigen::Vector3d(tx, ty, tz));
}

Rigid3d CamFromWorldFromTum(double tx, double ty, double tz, double qx, double qy, double qz, double qw) {
  const Rigid3d world_from_cam(Eigen::Quaterniond(qw, qx, qy, qz), Eigen::Vector3d(tx, ty, tz));
  return world_from_cam.Inverse();
}

void CamFromWorldToTum(const Rigid3d& cam_from_world, double out[7]) {
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  out[0] = world_from_cam.translation.x();
  out[1] = world_from_cam.translation.y();
  out[2] = world_from_cam.translation.z();
  out[3] = world_from_cam.rotation.x();
  out[4] = world_from_cam.rotation.y();
  out[5] = world_from_cam.rotation.z();
  out[6] = world_from_cam.rotation.w();
}

Rigid3d InterpolatePose(const Rigid3d& cam_from_world_a, const Rigid3d& cam_from_world_b, double s) {
  const Rigid3d world_from_a = cam_from_world_a.Inverse();
  const Rigid3d world_from_b = cam_from_world_b.Inverse();
  const Eigen::Quaterniond rotation = world_from_a.rotation.slerp(s, world_from_b.rotation);
  const Eigen::Vector3d center = (1.0 - s) * world_from_a.translation + s * world_from_b.translation;
  return Rigid3d(rotation, center).Inverse();
}

double RotationErrorDeg(const Rigid3d& a, const Rigid3d& b) {
  const double angle = a.rotation.angularDistance(b.rotation);
  return angle * 180.0 / M_PI;
}

double CenterErrorM(const Rigid3d& cam_from_world_a, const Rigid3d& cam_from_world_b) {
  return (CameraCenterInWorld(cam_from_world_a) - CameraCenterInWorld(cam_from_world_b)).norm();
}

}  // namespace dnd
