#include "fusion/depth_fusion.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/error.h"
#include "tests/fusion/synthetic_planes.h"

namespace dnd {
namespace {

double DistanceToScene(const std::vector<test::SynthPlane>& planes, const Eigen::Vector3d& p) {
  double best = 1e9;
  for (const auto& plane : planes) best = std::min(best, std::abs(plane.normal.dot(p) - plane.offset));
  return best;
}

std::vector<FusionView> ToFusionViews(const std::vector<test::SynthView>& synth) {
  std::vector<FusionView> views;
  for (const auto& s : synth) {
    FusionView v;
    v.camera = s.camera;
    v.cam_from_world = s.cam_from_world;
    v.depth = s.depth.clone();
    v.normal = s.normal.clone();
    v.image = s.image;
    views.push_back(v);
  }
  return views;
}

// The --dense path: GT depth of posed views of planes fuses into points on the planes.
TEST(DepthFusion, GroundTruthDepthOfPlanesFusesOntoThePlanes) {
  const auto planes = test::MakePlanesScene();
  const auto views = ToFusionViews(test::RenderPlanesViews(4, 96, 72, 0.15, planes));
  DepthFusionOptions options;
  options.min_consistent_views = 3;
  const DepthFusionResult result = FuseDepthMaps(views, options);
  ASSERT_GT(result.points.size(), 5000u) << result.Summary();
  double worst = 0;
  for (const auto& p : result.points) {
    worst = std::max(worst, DistanceToScene(planes, p.point_in_world.cast<double>()));
    EXPECT_GE(p.num_views, 3);
    EXPECT_NEAR(p.normal.norm(), 1.0f, 1e-4f);
  }
  // Averaging witnesses rounded to their nearest pixel stays on the plane (the
  // planes are flat, so averages of points on a plane stay on it) up to float error.
  EXPECT_LT(worst, 1e-3) << "a fused point is " << worst << " m off the planes";
  // Each view's neighbours were found by overlap.
  for (const auto& n : result.neighbors) EXPECT_EQ(n.size(), 3u);
}

TEST(DepthFusion, DistortedCamerasGoThroughTheModel) {
  const auto planes = test::MakePlanesScene();
  const Camera camera = Camera::FromModel("OPENCV", 96, 72, {86.4, 86.4, 47.5, 35.5, 0.2, -0.3, 0.001, -0.002});
  std::vector<test::SynthView> synth;
  for (int i = 0; i < 3; ++i)
    synth.push_back(test::RenderView(planes, camera, test::LookAt({-0.1 + 0.1 * i, -0.1, 0}, {0, 0.2, 4})));
  DepthFusionOptions options;
  options.min_consistent_views = 3;
  options.max_relative_depth_error = 0.005;
  const DepthFusionResult result = FuseDepthMaps(ToFusionViews(synth), options);
  ASSERT_GT(result.points.size(), 3000u) << result.Summary();
  // With a pinhole assumption the distorted rays would miss each other by far more
  // than 0.5 %; the consistent points must lie on the planes.
  for (const auto& p : result.points) ASSERT_LT(DistanceToScene(planes, p.point_in_world.cast<double>()), 2e-3);
}

TEST(DepthFusion, KViewFilteringRemovesAnOutlierView) {
  const auto planes = test::MakePlanesScene();
  auto views = ToFusionViews(test::RenderPlanesViews(5, 96, 72, 0.12, planes));
  // One view's depth is wrong by 8 % (a bad sensor frame or a wrong MVS view).
  views[2].depth *= 1.08;
  views[2].normal = cv::Mat();  // no normals: depth alone must reject it
  DepthFusionOptions options;
  options.min_consistent_views = 3;
  options.max_relative_depth_error = 0.01;
  for (auto& v : views) v.neighbors.clear();
  for (int i = 0; i < 5; ++i)
    for (int j = 0; j < 5; ++j)
      if (j != i) views[i].neighbors.push_back(j);
  const DepthFusionResult strict = FuseDepthMaps(views, options);
  ASSERT_GT(strict.points.size(), 3000u);
  for (const auto& p : strict.points) ASSERT_LT(DistanceToScene(planes, p.point_in_world.cast<double>()), 1e-3);

  // k = 1 keeps every pixel, so the outlier view's points must show up: this
  // proves the test above could fail.
  options.min_consistent_views = 1;
  options.deduplicate = false;
  const DepthFusionResult loose = FuseDepthMaps(views, options);
  int off_plane = 0;
  for (const auto& p : loose.points)
    if (DistanceToScene(planes, p.point_in_world.cast<double>()) > 0.05) ++off_plane;
  EXPECT_GT(off_plane, 1000);
}

TEST(DepthFusion, DeduplicationEmitsEachSurfacePointAboutOnce) {
  const auto planes = test::MakePlanesScene();
  const auto views = ToFusionViews(test::RenderPlanesViews(4, 96, 72, 0.1, planes));
  DepthFusionOptions options;
  options.min_consistent_views = 2;
  options.deduplicate = false;
  const size_t all = FuseDepthMaps(views, options).points.size();
  options.deduplicate = true;
  const DepthFusionResult dedup = FuseDepthMaps(views, options);
  EXPECT_LT(dedup.points.size(), 0.5 * all);
  EXPECT_GT(dedup.duplicate_pixels, 0);
  // Same input, same output.
  const DepthFusionResult again = FuseDepthMaps(views, options);
  ASSERT_EQ(again.points.size(), dedup.points.size());
  for (size_t i = 0; i < again.points.size(); ++i)
    ASSERT_EQ(again.points[i].point_in_world, dedup.points[i].point_in_world);
}

TEST(DepthFusion, DeduplicationWithOneSidedNeighbours) {
  // View 0 lists one neighbour only, so it can never reach k = 3 by itself; its
  // pixels must not make the other views' points count as duplicates.
  const auto planes = test::MakePlanesScene();
  auto views = ToFusionViews(test::RenderPlanesViews(4, 64, 48, 0.1, planes));
  views[0].neighbors = {1};
  views[1].neighbors = {0, 2, 3};
  views[2].neighbors = {0, 1, 3};
  views[3].neighbors = {0, 1, 2};
  DepthFusionOptions options;
  options.min_consistent_views = 3;
  const DepthFusionResult result = FuseDepthMaps(views, options);
  // About one view's worth of surface, emitted once.
  EXPECT_GT(result.points.size(), 0.6 * 64 * 48) << result.Summary();
  EXPECT_LT(result.points.size(), 1.5 * 64 * 48) << result.Summary();
}

TEST(DepthFusion, BadInputThrows) {
  const auto planes = test::MakePlanesScene();
  auto views = ToFusionViews(test::RenderPlanesViews(2, 64, 48, 0.1, planes));
  DepthFusionOptions options;
  auto wrong_size = views;
  wrong_size[1].depth = cv::Mat(10, 10, CV_32FC1, cv::Scalar(1));
  EXPECT_THROW(FuseDepthMaps(wrong_size, options), InputError);
  auto bad_neighbor = views;
  bad_neighbor[0].neighbors = {7};
  EXPECT_THROW(FuseDepthMaps(bad_neighbor, options), InputError);
  options.min_consistent_views = 0;
  EXPECT_THROW(FuseDepthMaps(views, options), InputError);
  std::string why;
  EXPECT_FALSE(options.Check(&why));
  EXPECT_NE(why.find("min_consistent_views"), std::string::npos);
  // Fewer views than k: an empty cloud, not an error.
  options.min_consistent_views = 3;
  EXPECT_TRUE(FuseDepthMaps(views, options).points.empty());
}

}  // namespace
}  // namespace dnd
