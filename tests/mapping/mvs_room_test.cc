// MVS on a textured synthetic room, scored like ETH3D against the room's analytic
// surfaces (mapping/surface_completeness.h), and the see-through case of issue 20:
// an untextured pillar in front of a textured wall must not let the views' depth
// maps claim the wall through it, or the wall's points would list those views as
// observers and the prior would trust them from there.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "mapping/mvs.h"
#include "mapping/surface_completeness.h"
#include "tests/fusion/synthetic_planes.h"
#include "tests/mapping/planes_mvs_views.h"

namespace dnd {
namespace {

// World frame of synthetic_planes.h (y down, z forward). The room: back wall z = 4,
// floor y = 1, side walls x = -2 and x = 2, all textured, 1 m either side of y = 0.
std::vector<test::SynthPlane> RoomPlanes() {
  return {test::MakePlane({0, 0, 4}, {1, 0, 0}, {0, 1, 0}, 2, 1, 11),
          test::MakePlane({0, 1, 2}, {1, 0, 0}, {0, 0, 1}, 2, 2, 23),
          test::MakePlane({-2, 0, 2}, {0, 0, 1}, {0, 1, 0}, 2, 1, 37),
          test::MakePlane({2, 0, 2}, {0, 0, 1}, {0, 1, 0}, 2, 1, 41)};
}

// The same room as scene.json describes it (plus the pillar's box when asked).
AnalyticScene RoomScene(bool pillar) {
  nlohmann::json scene = nlohmann::json::parse(R"({
    "planes": [
      {"name": "back", "axis": 2, "offset": 4, "min": [-2, -1, 4], "max": [2, 1, 4]},
      {"name": "floor", "axis": 1, "offset": 1, "min": [-2, 1, 0], "max": [2, 1, 4]},
      {"name": "left", "axis": 0, "offset": -2, "min": [-2, -1, 0], "max": [-2, 1, 4]},
      {"name": "right", "axis": 0, "offset": 2, "min": [2, -1, 0], "max": [2, 1, 4]}],
    "boxes": []})");
  if (pillar) scene["boxes"].push_back({{"name", "pillar"}, {"min", {-0.3, -1, 2.2}}, {"max", {0.0, 1, 2.5}}});
  return AnalyticScene::FromJson(scene);
}

// Six cameras on a 1 m arc at z = 0, looking at the back wall.
std::vector<test::SynthView> RenderWalk(const std::vector<test::SynthPlane>& planes) {
  const int width = 160, height = 120;
  const double f = 0.9 * width;
  const Camera camera = Camera::Pinhole(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0);
  std::vector<test::SynthView> views;
  for (int i = 0; i < 6; ++i) {
    const double x = 0.2 * (i - 2.5);
    views.push_back(test::RenderView(planes, camera, test::LookAt({x, -0.1 + 0.04 * (i % 2), 0}, {0.2 * x, 0.2, 4})));
  }
  return views;
}

std::vector<SurfaceView> SurfaceViews(const std::vector<test::SynthView>& synth) {
  std::vector<SurfaceView> views;
  for (const auto& s : synth) views.push_back({s.camera, s.cam_from_world});
  return views;
}

std::vector<Eigen::Vector3d> Positions(const std::vector<FusedPoint>& points) {
  std::vector<Eigen::Vector3d> out;
  for (const FusedPoint& p : points) out.push_back(p.point_in_world.cast<double>());
  return out;
}

MvsOptions RoomOptions() {
  MvsOptions options;
  options.num_neighbors = 4;
  return options;
}

TEST(MvsRoom, TexturedRoomAccuracyAndCompleteness) {
  const auto synth = RenderWalk(RoomPlanes());
  const MvsResult result = ComputeMvs(test::ToMvsViews(synth, 1.0, 8.0), RoomOptions());
  const SurfaceCompletenessReport r = MeasureAccuracyCompleteness(
      Positions(result.points), RoomScene(false), SurfaceViews(synth), SurfaceCompletenessOptions{});
  SCOPED_TRACE(r.ToMarkdown());
  ASSERT_GT(r.all.points, 5000);
  ASSERT_GT(r.all.samples, 20000);
  // Accuracy: the fused points lie on the walls.
  EXPECT_LT(r.all.accuracy_mean_m, 0.01);
  EXPECT_LT(r.all.accuracy_p95_m, 0.035);  // measured 0.031 (the side walls' 0.044-0.053 pull it up)
  EXPECT_GT(r.all.accuracy[0], 0.9);  // within 2 cm
  // Completeness of what the six views see (thresholds 2 / 5 / 10 cm).
  EXPECT_GT(r.all.completeness[0], 0.5);
  EXPECT_GT(r.all.completeness[1], 0.6);
  // The back wall, which every view sees well, nearly whole.
  EXPECT_EQ(r.surfaces[0].surface, "back");
  EXPECT_GT(r.surfaces[0].completeness[1], 0.8);
}

// An untextured pillar 1.5 m in front of the textured back wall: MVS cannot put
// depth on it, and with the centre texture gate (off by default, see mvs.h) its
// views do not claim the wall through it either.
TEST(MvsRoom, UntexturedPillarIsNotSeenThrough) {
  std::vector<test::SynthPlane> planes = RoomPlanes();
  const size_t first_pillar_face = planes.size();
  planes.push_back(test::MakePlane({-0.15, 0, 2.2}, {1, 0, 0}, {0, 1, 0}, 0.15, 1, 5));   // front
  planes.push_back(test::MakePlane({-0.3, 0, 2.35}, {0, 0, 1}, {0, 1, 0}, 0.15, 1, 6));   // left
  planes.push_back(test::MakePlane({0.0, 0, 2.35}, {0, 0, 1}, {0, 1, 0}, 0.15, 1, 7));    // right
  auto synth = RenderWalk(planes);
  // Paint the pillar plain: one grey level plus about 0.7 grey levels of noise.
  cv::RNG rng(5);
  std::vector<cv::Mat> on_pillar;
  for (auto& s : synth) {
    cv::Mat mask(s.camera.height, s.camera.width, CV_8UC1, cv::Scalar(0));
    const Eigen::Matrix3d world_from_cam = s.cam_from_world.RotationMatrix().transpose();
    const Eigen::Vector3d center = CameraCenterInWorld(s.cam_from_world);
    for (int y = 0; y < mask.rows; ++y)
      for (int x = 0; x < mask.cols; ++x) {
        int k = -1;
        test::Intersect(planes, center, world_from_cam * s.camera.CamFromImg(Eigen::Vector2d(x, y)), &k);
        if (k < static_cast<int>(first_pillar_face)) continue;
        mask.at<uint8_t>(y, x) = 1;
        s.image.at<cv::Vec3b>(y, x) = cv::Vec3b::all(cv::saturate_cast<uint8_t>(140.0 + rng.gaussian(0.7)));
      }
    on_pillar.push_back(mask);
  }
  MvsOptions options = RoomOptions();
  options.min_center_texture_std = 0.004;
  const MvsResult result = ComputeMvs(test::ToMvsViews(synth, 1.0, 8.0), options);

  // Per view: pillar pixels whose depth lies beyond the pillar (the wall seen through it).
  int pillar_pixels = 0, seen_through = 0;
  for (size_t i = 0; i < synth.size(); ++i) {
    const cv::Mat& d = result.views[i].depth;
    for (int y = 0; y < d.rows; ++y)
      for (int x = 0; x < d.cols; ++x) {
        if (!on_pillar[i].at<uint8_t>(y, x)) continue;
        ++pillar_pixels;
        seen_through += d.at<float>(y, x) > 1.05f * synth[i].depth.at<float>(y, x);
      }
  }
  // Without the centre texture gate (MvsOptions::min_center_texture_std) 12.5 % of
  // them did: the rim whose matching window reaches onto the wall; with it 3 %.
  ASSERT_GT(pillar_pixels, 10000);
  EXPECT_LT(static_cast<double>(seen_through) / pillar_pixels, 0.05) << seen_through << " of " << pillar_pixels;

  // Observers of the cloud: a view the pillar hides a point from is not one of them.
  const AnalyticScene scene = RoomScene(true);
  int observations = 0, through_pillar = 0;
  for (const FusedPoint& p : result.points) {
    const Eigen::Vector3d x = p.point_in_world.cast<double>();
    for (int v : p.views) {
      ++observations;
      const Eigen::Vector3d c = CameraCenterInWorld(synth[v].cam_from_world);
      // The pillar's box between the camera and the point (not at the point itself).
      const AnalyticScene::Box& box = scene.boxes[0];
      bool hit = false;
      for (int s = 1; s < 100 && !hit; ++s) {
        const Eigen::Vector3d q = c + (x - c) * (s / 100.0);
        hit = (q.array() > box.min.array() + 0.01).all() && (q.array() < box.max.array() - 0.01).all();
      }
      through_pillar += hit;
    }
  }
  ASSERT_GT(observations, 10000);
  EXPECT_LT(static_cast<double>(through_pillar) / observations, 0.005) << through_pillar << " of " << observations;
  // And the wall behind the pillar is still in the cloud, where views see it.
  const SurfaceCompletenessReport r =
      MeasureAccuracyCompleteness(Positions(result.points), scene, SurfaceViews(synth), SurfaceCompletenessOptions{});
  SCOPED_TRACE(r.ToMarkdown());
  EXPECT_GT(r.surfaces[0].completeness[1], 0.6);
  EXPECT_LT(r.all.accuracy_p95_m, 0.045);
}

}  // namespace
}  // namespace dnd
