// --source sfm at known poses with the two-view tracks COLMAP ignores by default
// (issue 20: a near surface seen by two frames is otherwise left without points):
// the angle those points are held to, and what they add on the analytic scene.
#include <algorithm>
#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>

#include "mapping/build_map.h"
#include "mapping/internal/build_sfm.h"
#include "tests/mapping/mini_scene.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

bool ColmapAvailable() { return test::RunCommand("QT_QPA_PLATFORM=offscreen colmap help > /dev/null 2>&1") == 0; }

TEST(SfmTriangulationAngle, IsTheWidestAngleBetweenObservingRays) {
  const Eigen::Vector3d point(0, 0, 2);
  const double half = std::tan(2.5 * M_PI / 180.0) * 2.0;  // a 5 deg angle at 2 m
  EXPECT_NEAR(internal::TriangulationAngleDeg(point, {{-half, 0, 0}, {half, 0, 0}}), 5.0, 1e-9);
  // A third camera beside one of them: still the widest pair.
  EXPECT_NEAR(internal::TriangulationAngleDeg(point, {{-half, 0, 0}, {half, 0, 0}, {0.5 * half, 0, 0}}), 5.0, 1e-9);
  // Two cameras on one ray see no depth; one camera sees none either.
  EXPECT_NEAR(internal::TriangulationAngleDeg(point, {{0, 0, 0}, {0, 0, 1}}), 0.0, 1e-9);
  EXPECT_EQ(internal::TriangulationAngleDeg(point, {{0, 0, 0}}), 0.0);
  // Opposite sides of the point: 180 deg.
  EXPECT_NEAR(internal::TriangulationAngleDeg(point, {{0, 0, 0}, {0, 0, 4}}), 180.0, 1e-9);
}

struct SfmMapAccuracy {
  size_t points = 0, two_view = 0;
  double min_two_view_angle_deg = 180;
  double median_rel = 0, p90_rel = 0;  // depth error along each observing ray, relative
};

SfmMapAccuracy Measure(const MapBundle& map, const Camera& camera) {
  SfmMapAccuracy a;
  a.points = map.points.size();
  std::vector<std::vector<Eigen::Vector3d>> observers(map.points.size());
  std::vector<double> rel;
  for (const MapImage& im : map.images) {
    cv::Mat bgr, gt;
    test::RenderMini(camera, im.cam_from_world, &bgr, &gt);
    for (size_t k = 0; k < im.keypoints.size(); ++k) {
      if (im.point_ids[k] < 0) continue;
      observers[im.point_ids[k]].push_back(CameraCenterInWorld(im.cam_from_world));
      const Eigen::Vector3d pc = im.cam_from_world * map.points[im.point_ids[k]].point_in_world.cast<double>();
      const float g = gt.at<float>(static_cast<int>(std::lround(im.keypoints[k].pt.y)),
                                   static_cast<int>(std::lround(im.keypoints[k].pt.x)));
      if (g > 0) rel.push_back(std::abs(pc.z() - g) / g);
    }
  }
  for (size_t p = 0; p < map.points.size(); ++p) {
    if (observers[p].size() != 2) continue;
    ++a.two_view;
    a.min_two_view_angle_deg = std::min(
        a.min_two_view_angle_deg,
        internal::TriangulationAngleDeg(map.points[p].point_in_world.cast<double>(), observers[p]));
  }
  if (rel.empty()) return a;
  std::sort(rel.begin(), rel.end());
  a.median_rel = rel[rel.size() / 2];
  a.p90_rel = rel[rel.size() * 9 / 10];
  return a;
}

TEST(SfmMap, TwoViewTracksWithAGoodAngleAddPointsOnTheSurfaces) {
  if (!ColmapAvailable()) GTEST_SKIP() << "colmap is not installed; skipping";
  const fs::path root = test::MakeTempDir("sfm_two_view") / "mapping";
  const Camera camera = test::MiniCamera(false);
  test::WriteMiniKapture(root, camera, test::MiniMappingPoses(8), /*with_depth=*/false);
  MapBuildOptions o;
  o.source = MapSource::kSfm;
  o.progress = false;
  o.features.max_features = 1500;
  o.threads = 2;
  o.triangulation.keep_two_view_tracks = false;  // COLMAP's default
  const SfmMapAccuracy ignored = Measure(BuildMap(root, o), camera);
  o.triangulation.keep_two_view_tracks = true;
  o.triangulation.min_two_view_angle_deg = 4.0;
  const SfmMapAccuracy kept = Measure(BuildMap(root, o), camera);
  std::printf("two-view tracks ignored: %zu points (%zu two-view), depth error median %.4f / 90%% %.4f\n",
              ignored.points, ignored.two_view, ignored.median_rel, ignored.p90_rel);
  std::printf("kept at >= 4 deg: %zu points (%zu two-view, smallest angle %.2f deg), median %.4f / 90%% %.4f\n",
              kept.points, kept.two_view, kept.min_two_view_angle_deg, kept.median_rel, kept.p90_rel);
  EXPECT_GT(kept.points, ignored.points + 50);
  EXPECT_GT(kept.two_view, 50u);
  EXPECT_LT(ignored.two_view, 20u);
  // Every two-image point kept meets the bound, measured from the bundle's own poses.
  EXPECT_GE(kept.min_two_view_angle_deg, 4.0 - 1e-3);
  // And they lie on the surfaces as the longer tracks do.
  EXPECT_LT(kept.median_rel, 0.01);
  EXPECT_LT(kept.p90_rel, std::max(0.03, 1.5 * ignored.p90_rel));
}

}  // namespace
}  // namespace dnd
