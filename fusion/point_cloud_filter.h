#pragma once
// Point-cloud clean-up after fusion, with PCL (Rusu & Cousins, "3D is here: Point
// Cloud Library", ICRA 2011) kept behind this header: statistical outlier removal
// (a point is dropped when its mean distance to its k nearest neighbours exceeds
// the global mean by stddev_mul standard deviations), voxel-grid downsampling
// (points of a voxel are replaced by their centroid; colour, normal and confidence
// are averaged, num_views is summed) and normal estimation (PCA of the k nearest
// neighbours, oriented to agree with the point's existing normal, else towards
// `viewpoint`). Units: metres, world frame.
#include <cstddef>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "fusion/depth_fusion.h"

namespace dnd {

struct PointCloudFilterOptions {
  // Statistical outlier removal; skipped when sor_mean_k <= 0.
  int sor_mean_k = 16;            // neighbours per point
  double sor_stddev_mul = 2.0;    // threshold in standard deviations
  // Voxel-grid downsampling; skipped when voxel_size <= 0. Metres.
  double voxel_size = 0.01;
  // Normal estimation; skipped when normal_k <= 0. Existing normals are replaced
  // only when recompute_normals is true or they are zero.
  int normal_k = 0;
  bool recompute_normals = false;
  // Orientation target for estimated normals that have no previous normal (world).
  Eigen::Vector3f viewpoint = Eigen::Vector3f::Zero();

  bool Check(std::string* why) const;
};

struct PointCloudFilterReport {
  std::size_t input_points = 0;
  std::size_t after_outlier_removal = 0;
  std::size_t after_voxel_grid = 0;
  std::size_t normals_estimated = 0;
  std::string Summary() const;  // one line
};

// Runs outlier removal, then the voxel grid, then normals, as enabled. Deterministic.
// Throws InputError when the options fail Check().
std::vector<FusedPoint> FilterPointCloud(const std::vector<FusedPoint>& points,
                                         const PointCloudFilterOptions& options,
                                         PointCloudFilterReport* report = nullptr);

// The three steps on their own (same semantics as above).
std::vector<FusedPoint> RemoveStatisticalOutliers(const std::vector<FusedPoint>& points,
                                                  int mean_k, double stddev_mul);
std::vector<FusedPoint> VoxelGridDownsample(const std::vector<FusedPoint>& points,
                                            double voxel_size);
// Fills `normal` in place; returns how many normals were estimated.
std::size_t EstimateNormals(std::vector<FusedPoint>* points, int k, bool recompute,
                            const Eigen::Vector3f& viewpoint);

}  // namespace dnd
