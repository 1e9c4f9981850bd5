// Which views see a fused point and which looked through it (fusion/
// observing_views.h), as MVS uses them on its cloud: known answers with exact depth
// maps, including an occluded view and one that looks elsewhere.
#include <gtest/gtest.h>

#include <vector>

#include "core/error.h"
#include "fusion/observing_views.h"
#include "mapping/mvs.h"
#include "tests/fusion/synthetic_planes.h"
#include "tests/mapping/planes_mvs_views.h"

namespace dnd {
namespace {

FusionView ToFusionView(const test::SynthView& s) {
  FusionView f;
  f.camera = s.camera;
  f.cam_from_world = s.cam_from_world;
  f.depth = s.depth;
  return f;
}

TEST(MvsObservingViews, OccludedAndOutsideViewsAreNotObservers) {
  // Back wall at z = 4; a small screen at z = 1 in front of camera 1 only.
  std::vector<test::SynthPlane> planes = test::MakePlanesScene();
  planes.push_back(test::MakePlane({1.0, 0.0, 1.0}, {1, 0, 0}, {0, 1, 0}, 0.3, 0.3, 41));
  const Camera camera = Camera::Pinhole(80, 60, 72, 72, 39.5, 29.5);
  std::vector<test::SynthView> synth;
  synth.push_back(test::RenderView(planes, camera, test::LookAt({0, 0, 0}, {0, 0, 4})));      // sees it
  synth.push_back(test::RenderView(planes, camera, test::LookAt({1.0, 0, 0}, {1.0, 0, 4})));  // screen in front
  synth.push_back(test::RenderView(planes, camera, test::LookAt({0, 0, 0}, {4, 0, 0.5})));    // looks away
  synth.push_back(test::RenderView(planes, camera, test::LookAt({0.3, 0, 0}, {0.5, 0, 4})));  // sees it
  std::vector<FusionView> views;
  for (const auto& s : synth) views.push_back(ToFusionView(s));
  views.push_back(views[0]);
  views.back().depth = cv::Mat();  // a view without a depth map is skipped

  // A wall point that camera 1 sees through the screen's middle.
  FusedPoint p;
  p.point_in_world = Eigen::Vector3f(1.0f, 0.0f, 4.0f);
  std::vector<FusedPoint> points = {p, p};
  points[1].point_in_world = Eigen::Vector3f(1.0f, 0.0f, 4.2f);  // 5 % behind the wall: nobody sees it
  AttachObservingViews(views, 0.01, &points);
  EXPECT_EQ(points[0].views, (std::vector<int>{0, 3}));
  EXPECT_TRUE(points[1].views.empty());

  // Free space: a point floating 1 m in front of the wall is seen through by the
  // two views that see the wall there; camera 1's screen hides it (not through).
  std::vector<FusedPoint> floating = {p, p};
  floating[0].point_in_world = Eigen::Vector3f(1.0f, 0.0f, 3.0f);
  EXPECT_EQ(CountSeenThrough(views, 0.03, floating), (std::vector<int>{2, 0}));

  views[0].depth = cv::Mat(10, 10, CV_32FC1, cv::Scalar(1));
  EXPECT_THROW(AttachObservingViews(views, 0.01, &points), InputError);
}

// Every point of the MVS cloud lists the views that see it: at least the k views
// fusion required, each of which indeed sees it in the exact depth.
TEST(MvsObservingViews, CloudPointsCarryTheirObservers) {
  const auto planes = test::MakePlanesScene();
  const auto synth = test::RenderPlanesViews(4, 96, 72, 0.15, planes);
  std::vector<MvsView> views = test::ToMvsViews(synth);
  MvsOptions options;
  options.num_neighbors = 3;
  options.num_iterations = 2;
  options.fusion.min_consistent_views = 3;
  const MvsResult result = ComputeMvs(views, options);
  ASSERT_GT(result.points.size(), 500u) << result.Summary();
  int checked = 0, confirmed = 0, with_enough = 0;
  for (const auto& p : result.points) {
    with_enough += p.views.size() >= 2;  // voxel centroids may drift off one view's pixel
    for (int j : p.views) {
      ASSERT_GE(j, 0);
      ASSERT_LT(j, 4);
      const Eigen::Vector3d pc = synth[j].cam_from_world * p.point_in_world.cast<double>();
      const Eigen::Vector2d px = synth[j].camera.ImgFromCam(pc);
      const int u = static_cast<int>(std::lround(px.x())), w = static_cast<int>(std::lround(px.y()));
      const float g = synth[j].depth.at<float>(w, u);
      ++checked;
      confirmed += g > 0 && std::abs(pc.z() - g) < 0.03 * g;
    }
  }
  EXPECT_GT(with_enough, 0.95 * result.points.size());
  EXPECT_GT(confirmed, 0.97 * checked);
}

// A real recording's poses put each view's depth a few per cent off (TUM fr1: per-view
// medians 0.88-1.05 of the sensor's). MVS's free-space margin must not read that spread
// as free space: with 3 % the views 4 % far saw through the points of the views 4 % near
// and kept only the far ones (TUM's cloud 6 % too far, docs/mapping.md). A point 25 %
// in front of the wall is still seen through.
TEST(MvsObservingViews, ViewsAFewPercentApartDoNotSeeThroughEachOther) {
  const std::vector<test::SynthPlane> planes = test::MakePlanesScene();  // back wall at z = 4
  const Camera camera = Camera::Pinhole(80, 60, 72, 72, 39.5, 29.5);
  const std::vector<double> scales = {0.96, 0.98, 1.02, 1.04};
  std::vector<FusionView> views;
  for (size_t i = 0; i < scales.size(); ++i) {
    const double x = 0.2 * static_cast<double>(i);
    FusionView v = ToFusionView(test::RenderView(planes, camera, test::LookAt({x, 0, 0}, {x, 0, 4})));
    v.depth *= scales[i];
    views.push_back(v);
  }
  // Each view's cloud: the wall point on its own axis, at its own (scaled) depth.
  std::vector<FusedPoint> points(scales.size());
  for (size_t i = 0; i < scales.size(); ++i)
    points[i].point_in_world = Eigen::Vector3f(0.2f * static_cast<float>(i), 0.0f, static_cast<float>(4.0 * scales[i]));
  const double margin = MvsOptions{}.seen_through_margin;
  EXPECT_EQ(CountSeenThrough(views, margin, points), std::vector<int>(scales.size(), 0));
  EXPECT_GT(CountSeenThrough(views, 0.03, points)[0], 0);  // what the old margin did

  FusedPoint floating;
  floating.point_in_world = Eigen::Vector3f(0.3f, 0.0f, 3.0f);
  EXPECT_GE(CountSeenThrough(views, margin, {floating})[0], 2);
}

}  // namespace
}  // namespace dnd
