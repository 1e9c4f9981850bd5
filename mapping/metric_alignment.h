#pragma once
// Similarity alignment of a reconstruction in an arbitrary frame and scale (COLMAP's
// `mapper` output) to a metric reference: the known camera centres of the mapping
// run. Umeyama's closed form ("Least-squares estimation of transformation parameters
// between two point patterns", TPAMI 1991) inside RANSAC (Fischler & Bolles 1981)
// over minimal samples of 3 correspondences, refined on all inliers.
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/rigid3.h"

namespace dnd {

// dst = scale * rotation * src + translation.
struct Sim3d {
  double scale = 1.0;
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Eigen::Vector3d operator*(const Eigen::Vector3d& point) const {
    return scale * (rotation * point) + translation;
  }
  Sim3d Inverse() const;
  // A cam_from_world pose of the source frame expressed in the target frame (metric
  // camera coordinates: the camera frame is scaled with the world).
  Rigid3d TransformPose(const Rigid3d& cam_from_src) const;
};

// Closed-form least squares; needs >= 3 non-collinear pairs (returns false otherwise).
bool EstimateSim3Umeyama(const std::vector<Eigen::Vector3d>& src,
                         const std::vector<Eigen::Vector3d>& dst, Sim3d* sim3);

struct Sim3RansacOptions {
  double max_error_m = 0.05;   // inlier threshold on |sim3 * src - dst|, target units (metres)
  int max_iterations = 2000;
  double confidence = 0.9999;  // adaptive stopping
  int min_inliers = 3;         // below: alignment fails
  uint64_t seed = 0;           // sampling seed
  bool Check(std::string* why) const;
};

struct Sim3RansacResult {
  bool success = false;
  std::string reason;          // why not, when !success
  Sim3d sim3;                  // dst_from_src
  std::vector<char> inliers;   // per pair
  int num_inliers = 0;
  double rms_error_m = 0.0;    // over inliers, after refinement
  double max_error_m = 0.0;    // over inliers
  int iterations = 0;
};

// Robust similarity dst_from_src. Throws InputError when sizes differ or options fail
// Check; too few pairs or inliers is a result (success = false, reason).
Sim3RansacResult EstimateSim3Ransac(const std::vector<Eigen::Vector3d>& src,
                                    const std::vector<Eigen::Vector3d>& dst,
                                    const Sim3RansacOptions& options = {});

// Robust similarity from posed cameras: cam_from_src[i] and cam_from_dst[i] are the
// same camera in the two frames. Unlike centres alone, this stays determined when
// the camera centres are (nearly) collinear, as on a straight mapping walk: each
// hypothesis takes its rotation from one camera (dst_from_src = R_dst^T R_src) and
// scale and translation from two centres; inliers must agree in centre (max_error_m)
// and rotation (max_rotation_deg); the refinement averages the inliers' rotations
// (chordal mean) and solves scale and translation by least squares.
Sim3RansacResult EstimateSim3FromPosesRansac(const std::vector<Rigid3d>& cam_from_src,
                                             const std::vector<Rigid3d>& cam_from_dst,
                                             const Sim3RansacOptions& options = {}, double max_rotation_deg = 2.0);

}  // namespace dnd
