#include "mapping/mvs.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "tests/fusion/synthetic_planes.h"
#include "tests/mapping/planes_mvs_views.h"

namespace dnd {
namespace {

struct DepthStats {
  double median_rel = 1.0;   // over valid estimates with GT
  double valid_fraction = 0;  // estimates / GT pixels
  double within_2pct = 0;     // share of estimates within 2 % of GT
};

DepthStats Compare(const cv::Mat& est, const cv::Mat& gt) {
  std::vector<double> rel;
  int gt_pixels = 0;
  for (int y = 0; y < gt.rows; ++y)
    for (int x = 0; x < gt.cols; ++x) {
      const float g = gt.at<float>(y, x);
      if (!(g > 0)) continue;
      ++gt_pixels;
      const float e = est.at<float>(y, x);
      if (e > 0) rel.push_back(std::abs(e - g) / g);
    }
  DepthStats s;
  if (rel.empty()) return s;
  s.valid_fraction = static_cast<double>(rel.size()) / gt_pixels;
  s.within_2pct = std::count_if(rel.begin(), rel.end(), [](double r) { return r < 0.02; }) / static_cast<double>(rel.size());
  std::nth_element(rel.begin(), rel.begin() + rel.size() / 2, rel.end());
  s.median_rel = rel[rel.size() / 2];
  return s;
}

double DistanceToScene(const std::vector<test::SynthPlane>& planes, const Eigen::Vector3d& p) {
  double best = 1e9;
  for (const auto& plane : planes) best = std::min(best, std::abs(plane.normal.dot(p) - plane.offset));
  return best;
}

// Five views of textured planes at 160x120: the depth of every view matches the
// analytic depth, and the fused cloud lies on the planes.
TEST(MvsPatchMatch, PlanesSceneDepthAndFusedCloud) {
  const auto planes = test::MakePlanesScene();
  const auto synth = test::RenderPlanesViews(5, 160, 120, 0.15, planes);
  MvsOptions options;
  options.num_neighbors = 4;
  options.fusion.min_consistent_views = 3;
  options.filter.voxel_size = 0.01;
  const MvsResult result = ComputeMvs(test::ToMvsViews(synth), options);
  ASSERT_EQ(result.views.size(), synth.size());
  for (size_t i = 0; i < synth.size(); ++i) {
    const DepthStats s = Compare(result.views[i].depth, synth[i].depth);
    SCOPED_TRACE("view " + std::to_string(i));
    EXPECT_LT(s.median_rel, 0.01);
    EXPECT_GE(s.valid_fraction, 0.6);
    EXPECT_GE(s.within_2pct, 0.9);
    EXPECT_EQ(result.views[i].neighbors.size(), 4u);
    EXPECT_EQ(result.views[i].camera.width, 160);
  }
  ASSERT_GT(result.points.size(), 3000u) << result.Summary();
  std::vector<double> dist;
  for (const auto& p : result.points) dist.push_back(DistanceToScene(planes, p.point_in_world.cast<double>()));
  std::nth_element(dist.begin(), dist.begin() + dist.size() / 2, dist.end());
  EXPECT_LT(dist[dist.size() / 2], 0.01);
  const double near = std::count_if(dist.begin(), dist.end(), [](double d) { return d < 0.05; });
  EXPECT_GT(near / dist.size(), 0.97);
}

// A distorted camera is undistorted internally; the working camera is PINHOLE and
// downscaled to max_image_size.
TEST(MvsPatchMatch, DistortedInputIsUndistortedAndDownscaled) {
  const auto planes = test::MakePlanesScene();
  const Camera camera = Camera::FromModel("OPENCV", 240, 180, {216, 216, 119.5, 89.5, 0.1, -0.1, 0.0005, 0.0005});
  std::vector<test::SynthView> synth;
  for (int i = 0; i < 4; ++i)
    synth.push_back(test::RenderView(planes, camera, test::LookAt({-0.2 + 0.13 * i, -0.1, 0}, {0, 0.2, 4})));
  MvsOptions options;
  options.max_image_size = 120;
  options.num_neighbors = 3;
  options.fuse = false;
  const MvsResult result = ComputeMvs(test::ToMvsViews(synth), options);
  ASSERT_EQ(result.views.size(), 4u);
  const MvsViewResult& v = result.views[1];
  EXPECT_EQ(v.camera.model, CameraModel::kPinhole);
  EXPECT_EQ(v.camera.width, 120);
  EXPECT_EQ(v.camera.height, 90);
  EXPECT_TRUE(result.points.empty());
  // GT in the working camera: render the same pose with it.
  const test::SynthView gt = test::RenderView(planes, v.camera, v.cam_from_world);
  const DepthStats s = Compare(v.depth, gt.depth);
  EXPECT_LT(s.median_rel, 0.015);
  EXPECT_GE(s.valid_fraction, 0.5);
  // Normals of valid pixels face the camera.
  for (int y = 0; y < v.depth.rows; ++y)
    for (int x = 0; x < v.depth.cols; ++x)
      if (v.depth.at<float>(y, x) > 0) {
        const cv::Vec3f n = v.normal.at<cv::Vec3f>(y, x);
        const Eigen::Vector3d ray = v.camera.CamFromImg(Eigen::Vector2d(x, y));
        ASSERT_LT(Eigen::Vector3d(n[0], n[1], n[2]).dot(ray), 0.0);
        ASSERT_GT(v.confidence.at<float>(y, x), 0.f);
      }
}

TEST(MvsPatchMatch, SameSeedSameMaps) {
  const auto planes = test::MakePlanesScene();
  const auto views = test::ToMvsViews(test::RenderPlanesViews(3, 64, 48, 0.15, planes));
  MvsOptions options;
  options.num_iterations = 2;
  options.fuse = false;
  const MvsResult a = ComputeMvs(views, options);
  const MvsResult b = ComputeMvs(views, options);
  for (size_t i = 0; i < views.size(); ++i) {
    ASSERT_EQ(cv::norm(a.views[i].depth, b.views[i].depth, cv::NORM_INF), 0.0);
    ASSERT_EQ(cv::norm(a.views[i].normal, b.views[i].normal, cv::NORM_INF), 0.0);
  }
  options.seed = 8;
  const MvsResult c = ComputeMvs(views, options);
  EXPECT_GT(cv::norm(a.views[0].depth, c.views[0].depth, cv::NORM_INF), 0.0);
}

TEST(MvsPatchMatch, NeighboursBySharedPoints) {
  // Views 0..3; sparse points seen by (0,1) and (0,3) only, so view 0's neighbours
  // are 1 and 3 although view 2 overlaps too.
  const auto planes = test::MakePlanesScene();
  auto views = test::ToMvsViews(test::RenderPlanesViews(4, 48, 36, 0.2, planes));
  for (int k = 0; k < 50; ++k) {
    const Eigen::Vector3d p(-1.0 + 0.04 * k, 0.0, 4.0);
    for (int v : {0, 1, 3}) {
      views[v].points_in_world.push_back(p);
      views[v].point_ids.push_back(k);
    }
  }
  views[2].points_in_world.push_back({0, 0, 4});
  views[2].point_ids.push_back(999);
  MvsOptions options;
  options.num_iterations = 1;
  options.geom_iterations = 0;
  options.fuse = false;
  const MvsResult result = ComputeMvs(views, options);
  // Best first: view 3 has the wider baseline to view 0, so the larger angle weight.
  EXPECT_EQ(result.views[0].neighbors, (std::vector<int>{3, 1}));
}

TEST(MvsPatchMatch, NeighboursSpreadOverBaselinesRatherThanOneRevisit) {
  // View 0 at the origin; views 1-3 a revisit 0.40-0.42 m to its right (one
  // baseline, a centimetre apart); view 4 0.35 m above. All see the same points
  // 4 m away. The revisit's views each have the larger angle weight, but after the
  // first of them the others add views of the points from within 0.2 deg of it, so
  // the second neighbour is view 4; without the diversity term the revisit takes
  // the first three places.
  const auto planes = test::MakePlanesScene();
  const Camera camera = Camera::Pinhole(48, 36, 43.2, 43.2, 23.5, 17.5);
  std::vector<test::SynthView> synth;
  for (const Eigen::Vector3d& c : {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.40, 0, 0), Eigen::Vector3d(0.41, 0, 0),
                                   Eigen::Vector3d(0.42, 0, 0), Eigen::Vector3d(0, 0.35, 0)})
    synth.push_back(test::RenderView(planes, camera, test::LookAt(c, c + Eigen::Vector3d(0, 0, 4))));
  auto views = test::ToMvsViews(synth);
  for (int k = 0; k < 50; ++k) {
    const Eigen::Vector3d p(-1.0 + 0.04 * k, 0.1 * (k % 5), 4.0);
    for (MvsView& v : views) {
      v.points_in_world.push_back(p);
      v.point_ids.push_back(k);
    }
  }
  MvsOptions options;
  options.num_neighbors = 3;
  options.num_iterations = 1;
  options.geom_iterations = 0;
  options.fuse = false;
  const MvsResult spread = ComputeMvs(views, options);
  ASSERT_EQ(spread.views[0].neighbors.size(), 3u);
  EXPECT_GE(spread.views[0].neighbors[0], 1);
  EXPECT_LE(spread.views[0].neighbors[0], 3);
  EXPECT_EQ(spread.views[0].neighbors[1], 4);

  options.neighbor_diversity_deg = 0;
  const MvsResult revisit = ComputeMvs(views, options);
  std::vector<int> first3 = revisit.views[0].neighbors;
  std::sort(first3.begin(), first3.end());
  EXPECT_EQ(first3, (std::vector<int>{1, 2, 3}));
}

TEST(MvsPatchMatch, BadInputThrows) {
  const auto planes = test::MakePlanesScene();
  auto views = test::ToMvsViews(test::RenderPlanesViews(2, 32, 24, 0.2, planes));
  MvsOptions options;
  auto empty = views;
  empty[1].image = cv::Mat();
  EXPECT_THROW(ComputeMvs(empty, options), InputError);
  auto wrong = views;
  wrong[0].image = cv::Mat(10, 10, CV_8UC3);
  EXPECT_THROW(ComputeMvs(wrong, options), InputError);
  options.window_step = 0;
  std::string why;
  EXPECT_FALSE(options.Check(&why));
  EXPECT_THROW(ComputeMvs(views, options), InputError);
  options = MvsOptions();
  options.neighbor_diversity_deg = -1;
  EXPECT_FALSE(options.Check(&why));
  EXPECT_NE(why.find("neighbor_diversity_deg"), std::string::npos) << why;
  // One view: no neighbours, empty maps, no error.
  const MvsResult single = ComputeMvs({views[0]}, MvsOptions());
  ASSERT_EQ(single.views.size(), 1u);
  EXPECT_EQ(cv::countNonZero(single.views[0].depth), 0);
}

}  // namespace
}  // namespace dnd
