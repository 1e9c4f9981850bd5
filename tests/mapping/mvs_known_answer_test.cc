// Known-answer tests of the CPU PatchMatch (mapping/mvs.h) on analytic scenes:
// exact depth and normals of textured planes, and no depth on untextured ones.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "mapping/mvs.h"
#include "tests/fusion/synthetic_planes.h"
#include "tests/mapping/planes_mvs_views.h"

namespace dnd {
namespace {

double Median(std::vector<double> v) {
  if (v.empty()) return 1e9;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

// Index of the plane each pixel of `view` sees (-1 = none).
cv::Mat PlaneIds(const std::vector<test::SynthPlane>& planes, const test::SynthView& view) {
  cv::Mat ids(view.camera.height, view.camera.width, CV_32SC1, cv::Scalar(-1));
  const Eigen::Matrix3d world_from_cam = view.cam_from_world.RotationMatrix().transpose();
  const Eigen::Vector3d center = CameraCenterInWorld(view.cam_from_world);
  for (int y = 0; y < ids.rows; ++y)
    for (int x = 0; x < ids.cols; ++x) {
      int k = -1;
      test::Intersect(planes, center, world_from_cam * view.camera.CamFromImg(Eigen::Vector2d(x, y)), &k);
      ids.at<int>(y, x) = k;
    }
  return ids;
}

// Cameras on a short arc looking at the scene centre, as a walk past a wall.
std::vector<test::SynthView> RenderArc(const std::vector<test::SynthPlane>& planes, int count, int width, int height) {
  const double f = 0.9 * width;
  const Camera camera = Camera::Pinhole(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0);
  std::vector<test::SynthView> views;
  for (int i = 0; i < count; ++i) {
    const double x = 0.18 * (i - (count - 1) / 2.0);
    const double y = -0.1 + 0.04 * ((i % 2) ? 1 : -1);
    views.push_back(test::RenderView(planes, camera, test::LookAt({x, y, 0}, {0.15 * x, 0.1, 3.5})));
  }
  return views;
}

// A single textured plane, slanted 35 degrees about the vertical axis (depth 2.6 to
// 4.4 m across the image): PatchMatch recovers its depth within 1 % and its normal
// within a few degrees at nearly every pixel.
TEST(MvsKnownAnswer, SlantedTexturedPlaneDepthAndNormal) {
  const double slant = 35.0 * M_PI / 180.0;
  const std::vector<test::SynthPlane> planes = {
      test::MakePlane({0, 0, 3.5}, Eigen::Vector3d(std::cos(slant), 0, std::sin(slant)), {0, 1, 0}, 0, 0, 5)};
  const auto synth = RenderArc(planes, 5, 160, 120);
  MvsOptions options;
  options.num_neighbors = 4;
  options.fuse = false;
  const MvsResult result = ComputeMvs(test::ToMvsViews(synth, 1.0, 8.0), options);
  for (size_t i = 1; i + 1 < synth.size(); ++i) {
    SCOPED_TRACE("view " + std::to_string(i));
    const MvsViewResult& v = result.views[i];
    std::vector<double> rel, angle;
    int gt_pixels = 0;
    for (int y = 0; y < v.depth.rows; ++y)
      for (int x = 0; x < v.depth.cols; ++x) {
        const float g = synth[i].depth.at<float>(y, x);
        if (!(g > 0)) continue;
        ++gt_pixels;
        const float d = v.depth.at<float>(y, x);
        if (!(d > 0)) continue;
        rel.push_back(std::abs(d - g) / g);
        const cv::Vec3f n = v.normal.at<cv::Vec3f>(y, x), gn = synth[i].normal.at<cv::Vec3f>(y, x);
        angle.push_back(std::acos(std::clamp<double>(n.dot(gn), -1.0, 1.0)) * 180.0 / M_PI);
      }
    ASSERT_GT(gt_pixels, 0);
    const double valid = static_cast<double>(rel.size()) / gt_pixels;
    const double within_1pct =
        std::count_if(rel.begin(), rel.end(), [](double r) { return r < 0.01; }) / std::max<double>(1, rel.size());
    const double within_5deg =
        std::count_if(angle.begin(), angle.end(), [](double a) { return a < 5.0; }) / std::max<double>(1, angle.size());
    const double within_15deg =
        std::count_if(angle.begin(), angle.end(), [](double a) { return a < 15.0; }) / std::max<double>(1, angle.size());
    EXPECT_GE(valid, 0.8);
    EXPECT_LT(Median(rel), 0.003);
    // 0.945 for the least covered view at the default consistency bounds (3 px, 4 %,
    // set for real recordings' poses); 0.95 and more at 1.5 px and 2 %.
    EXPECT_GE(within_1pct, 0.93);
    // A 5 x 5 sample window pins the normal less tightly than the depth (measured:
    // median 4.1-4.9 degrees, 90 % within 10-12; a 11 x 11 window halves that at
    // five times the cost).
    EXPECT_LT(Median(angle), 6.0);
    EXPECT_GE(within_5deg, 0.45);
    EXPECT_GE(within_15deg, 0.9);
  }
}

// The back wall of the planes scene repainted with a smooth shading ramp and faint
// noise (what a plain wall looks like): NCC cannot localise a ramp, so the wall gets no depth,
// while the textured floor and panel in front of it still do, correctly.
TEST(MvsKnownAnswer, UntexturedWallGetsNoDepth) {
  const auto planes = test::MakePlanesScene();
  auto synth = RenderArc(planes, 5, 160, 120);
  cv::RNG rng(3);
  for (auto& s : synth) {
    const cv::Mat ids = PlaneIds(planes, s);
    const Eigen::Matrix3d world_from_cam = s.cam_from_world.RotationMatrix().transpose();
    const Eigen::Vector3d center = CameraCenterInWorld(s.cam_from_world);
    for (int y = 0; y < ids.rows; ++y)
      for (int x = 0; x < ids.cols; ++x) {
        if (ids.at<int>(y, x) != 0) continue;
        // World point on the wall (z = 4); brightness falls off across the wall.
        const Eigen::Vector3d dir = world_from_cam * s.camera.CamFromImg(Eigen::Vector2d(x, y));
        const Eigen::Vector3d hit = center + dir * ((4.0 - center.z()) / dir.z());
        // Plus sensor noise of about 0.7 grey levels, different in every image.
        const double level = 150.0 + 25.0 * hit.x() - 10.0 * hit.y() + rng.gaussian(0.7);
        s.image.at<cv::Vec3b>(y, x) = cv::Vec3b::all(cv::saturate_cast<uint8_t>(level));
      }
  }
  MvsOptions options;
  options.num_neighbors = 4;
  options.fuse = false;
  const MvsResult result = ComputeMvs(test::ToMvsViews(synth, 1.0, 8.0), options);
  for (size_t i = 0; i < synth.size(); ++i) {
    SCOPED_TRACE("view " + std::to_string(i));
    const cv::Mat ids = PlaneIds(planes, synth[i]);
    // Wall pixels whose matching window (radius 4) lies on the wall entirely; the
    // rim next to textured surfaces borrows their texture.
    cv::Mat wall_interior;
    cv::erode(ids == 0, wall_interior, cv::Mat::ones(2 * options.window_radius + 1, 2 * options.window_radius + 1, CV_8U));
    const cv::Mat& d = result.views[i].depth;
    int wall = 0, wall_with_depth = 0, textured = 0, textured_with_depth = 0;
    std::vector<double> rel;
    for (int y = 0; y < d.rows; ++y)
      for (int x = 0; x < d.cols; ++x) {
        const int k = ids.at<int>(y, x);
        const bool has = d.at<float>(y, x) > 0;
        if (wall_interior.at<uint8_t>(y, x)) {
          ++wall;
          wall_with_depth += has;
        } else if (k > 0) {
          ++textured;
          textured_with_depth += has;
          if (has) rel.push_back(std::abs(d.at<float>(y, x) - synth[i].depth.at<float>(y, x)) / synth[i].depth.at<float>(y, x));
        }
      }
    ASSERT_GT(wall, 1000);
    EXPECT_LT(static_cast<double>(wall_with_depth) / wall, 0.03);
    EXPECT_GT(static_cast<double>(textured_with_depth) / textured, 0.5);
    EXPECT_LT(Median(rel), 0.01);
  }
}

}  // namespace
}  // namespace dnd
