#include "fusion/point_cloud_filter.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/error.h"

namespace dnd {
namespace {

FusedPoint At(float x, float y, float z) {
  FusedPoint p;
  p.point_in_world = Eigen::Vector3f(x, y, z);
  p.num_views = 1;
  p.confidence = 1.f;
  return p;
}

TEST(PointCloudFilter, VoxelGridKeepsOnePointPerOccupiedVoxel) {
  // A 10x10x10 lattice at 1 cm pitch, offset half a pitch so no point sits on a
  // voxel face: a 2 cm grid has exactly 5x5x5 occupied voxels of 8 points each.
  std::vector<FusedPoint> points;
  for (int i = 0; i < 10; ++i)
    for (int j = 0; j < 10; ++j)
      for (int k = 0; k < 10; ++k) {
        FusedPoint p = At((i + 0.5f) * 0.01f, (j + 0.5f) * 0.01f, (k + 0.5f) * 0.01f);
        p.color = Eigen::Matrix<uint8_t, 3, 1>(i < 2 ? 100 : 200, 50, 0);
        points.push_back(p);
      }
  const auto out = VoxelGridDownsample(points, 0.02);
  ASSERT_EQ(out.size(), 125u);
  for (const auto& p : out) {
    EXPECT_EQ(p.num_views, 8);
    // The centroid of the 8 lattice points is the voxel centre.
    for (int a = 0; a < 3; ++a) {
      const float c = p.point_in_world[a] / 0.02f;
      EXPECT_NEAR(c - std::floor(c), 0.5f, 1e-3f);
    }
  }
  // Colours averaged: the first voxel column holds only i in {0, 1}.
  EXPECT_EQ(out.front().color[0], 100);
  // Off and empty inputs pass through.
  EXPECT_EQ(VoxelGridDownsample(points, 0.0).size(), points.size());
  EXPECT_TRUE(VoxelGridDownsample({}, 0.02).empty());
}

TEST(PointCloudFilter, VoxelGridHandlesVenueScaleExtents) {
  // 1 mm voxels over a 40 m span exceed PCL's 32-bit voxel index; the slabs keep
  // the result exact.
  std::vector<FusedPoint> points = {At(0, 0, 0), At(0.0001f, 0, 0), At(40, 30, 5), At(-40, -2, 3)};
  const auto out = VoxelGridDownsample(points, 0.001);
  EXPECT_EQ(out.size(), 3u);
}

TEST(PointCloudFilter, StatisticalOutlierRemovalDropsInjectedOutliers) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> plane(-0.5f, 0.5f), noise(-0.002f, 0.002f), far(2.0f, 3.0f);
  std::vector<FusedPoint> points;
  for (int i = 0; i < 3000; ++i) points.push_back(At(plane(rng), plane(rng), 2.0f + noise(rng)));
  const size_t inliers = points.size();
  // Sparse clutter 0.3 - 1.3 m off the plane (a point closer than that is not an outlier).
  for (int i = 0; i < 30; ++i) points.push_back(At(far(rng) - 2.5f, far(rng) - 2.5f, far(rng) + 0.3f));
  const auto out = RemoveStatisticalOutliers(points, 16, 2.0);
  int outliers_left = 0;
  for (const auto& p : out)
    if (std::abs(p.point_in_world.z() - 2.0f) > 0.01f) ++outliers_left;
  EXPECT_EQ(outliers_left, 0);
  EXPECT_GT(out.size(), 0.95 * inliers);
}

TEST(PointCloudFilter, NormalsOfAPlane) {
  // A tilted plane through (0, 0, 2): normal (0, -sin 30, -cos 30) faces the origin.
  const Eigen::Vector3f normal = Eigen::Vector3f(0, -std::sin(0.5236f), -std::cos(0.5236f)).normalized();
  const Eigen::Vector3f u = Eigen::Vector3f(1, 0, 0), v = normal.cross(u).normalized();
  std::vector<FusedPoint> points;
  for (int i = -20; i <= 20; ++i)
    for (int j = -20; j <= 20; ++j) {
      const Eigen::Vector3f p = Eigen::Vector3f(0, 0, 2) + 0.01f * i * u + 0.013f * j * v;
      points.push_back(At(p.x(), p.y(), p.z()));
    }
  const size_t estimated = EstimateNormals(&points, 12, false, Eigen::Vector3f::Zero());
  EXPECT_EQ(estimated, points.size());
  for (const auto& p : points) ASSERT_GT(p.normal.dot(normal), std::cos(1.0 * M_PI / 180.0));
  // An existing normal decides the orientation (and is not replaced unless asked).
  for (auto& p : points) p.normal = -normal;
  EXPECT_EQ(EstimateNormals(&points, 12, false, Eigen::Vector3f::Zero()), 0u);
  EXPECT_EQ(EstimateNormals(&points, 12, true, Eigen::Vector3f::Zero()), points.size());
  for (const auto& p : points) ASSERT_GT(p.normal.dot(-normal), 0.999f);
}

TEST(PointCloudFilter, FilterRunsAllStepsAndReports) {
  std::vector<FusedPoint> points;
  for (int i = 0; i < 50; ++i)
    for (int j = 0; j < 50; ++j) points.push_back(At(i * 0.004f, j * 0.004f, 1.f));
  points.push_back(At(5, 5, 5));
  PointCloudFilterOptions options;
  options.voxel_size = 0.02;
  options.normal_k = 10;
  options.viewpoint = Eigen::Vector3f(0, 0, 0);
  PointCloudFilterReport report;
  const auto out = FilterPointCloud(points, options, &report);
  EXPECT_EQ(report.input_points, points.size());
  EXPECT_EQ(report.after_outlier_removal, points.size() - 1);
  EXPECT_EQ(report.after_voxel_grid, out.size());
  EXPECT_EQ(out.size(), 100u);  // 0.2 m square, 2 cm voxels
  for (const auto& p : out) EXPECT_LT(p.normal.z(), -0.99f);  // faces the viewpoint at the origin
  options.voxel_size = -1;
  EXPECT_THROW(FilterPointCloud(points, options), InputError);
}

}  // namespace
}  // namespace dnd
