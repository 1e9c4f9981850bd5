#pragma once
// Rigid transforms. A pose is cam_from_world: x_cam = R * x_world + t, as COLMAP
// and kapture store it. Every variable names its direction (STYLE.md §9).
#include <Eigen/Core>
#include <Eigen/Geometry>

namespace dnd {

struct Rigid3d {
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Rigid3d() = default;
  Rigid3d(const Eigen::Quaterniond& r, const Eigen::Vector3d& t) : rotation(r.normalized()), translation(t) {}

  Rigid3d Inverse() const;
  Eigen::Matrix3d RotationMatrix() const { return rotation.toRotationMatrix(); }
  Eigen::Matrix<double, 3, 4> ToMatrix3x4() const;
  Eigen::Matrix4d ToMatrix4() const;
  static Rigid3d FromMatrix(const Eigen::Matrix3d& R, const Eigen::Vector3d& t);

  // Applies the transform to a point.
  Eigen::Vector3d operator*(const Eigen::Vector3d& point) const {
    return rotation * point + translation;
  }
  // Composition: (a_from_b * b_from_c) = a_from_c.
  Rigid3d operator*(const Rigid3d& other) const;
};

// For a cam_from_world pose, the camera centre in world coordinates.
Eigen::Vector3d CameraCenterInWorld(const Rigid3d& cam_from_world);

// kapture / COLMAP store cam_from_world with qw first: (qw qx qy qz tx ty tz).
Rigid3d CamFromWorldFromKapture(double qw, double qx, double qy, double qz,
                                double tx, double ty, double tz);
// TUM groundtruth.txt stores world_from_cam with qw last: (tx ty tz qx qy qz qw).
// Returns cam_from_world.
Rigid3d CamFromWorldFromTum(double tx, double ty, double tz,
                            double qx, double qy, double qz, double qw);
// The inverse of the above: fills tx ty tz qx qy qz qw (world_from_cam).
void CamFromWorldToTum(const Rigid3d& cam_from_world, double out[7]);

// Interpolates between two poses at fraction s in [0,1]: slerp on rotation, linear
// on the camera centre (so that the centre moves on a straight line, which is how a
// motion-capture trajectory is sampled), both expressed as world_from_cam.
Rigid3d InterpolatePose(const Rigid3d& cam_from_world_a, const Rigid3d& cam_from_world_b, double s);

// Angular distance between the rotations of two poses, degrees.
double RotationErrorDeg(const Rigid3d& a, const Rigid3d& b);
// Distance between the camera centres of two cam_from_world poses, metres.
double CenterErrorM(const Rigid3d& cam_from_world_a, const Rigid3d& cam_from_world_b);

}  // namespace dnd
