// ETH3D-style accuracy / completeness against scene.json surfaces: known answers for
// a camera looking down on a floor half hidden under a floating slab.
#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"
#include "mapping/surface_completeness.h"

namespace dnd {
namespace {

// Floor z = 0 over [0, 4] x [0, 4]; a slab [0, 4] x [0, 2] x [1, 1.1] floats above
// the half y < 2.
AnalyticScene SlabScene() {
  return AnalyticScene::FromJson(nlohmann::json::parse(R"({
    "planes": [{"name": "floor", "axis": 2, "offset": 0.0, "min": [0, 0, 0], "max": [4, 4, 0]}],
    "boxes": [{"name": "slab", "min": [0, 0, 1], "max": [4, 2, 1.1]}]
  })"));
}

// At (2, 2, 5) looking straight down (camera z = world -z), the whole floor in view.
// The slab's edge y = 2 lies under the camera, so it hides exactly the floor's half
// y < 2 and only its top face is seen.
SurfaceView LookingDown() {
  Eigen::Matrix3d R = Eigen::Vector3d(1, -1, -1).asDiagonal();
  return {Camera::Pinhole(200, 200, 100, 100, 100, 100), Rigid3d::FromMatrix(R, -R * Eigen::Vector3d(2, 2, 5))};
}

// 100 x 100 points on the seen floor at x < 2 (2 cm grid, 5 mm off the samples in
// y), plus `outliers` points 0.3 m above the floor at (3, 3).
std::vector<Eigen::Vector3d> HalfFloorCloud(int outliers) {
  std::vector<Eigen::Vector3d> cloud;
  for (int i = 0; i < 100; ++i)
    for (int j = 0; j < 100; ++j) cloud.emplace_back(0.01 + 0.02 * i, 2.015 + 0.02 * j, 0.0);
  for (int k = 0; k < outliers; ++k) cloud.emplace_back(3.0, 3.0, 0.3);
  return cloud;
}

TEST(EvalMapAccuracyCompleteness, HalfOfTheSeenFloorCoveredKnownAnswers) {
  const SurfaceCompletenessReport r =
      MeasureAccuracyCompleteness(HalfFloorCloud(1000), SlabScene(), {LookingDown()}, SurfaceCompletenessOptions{});
  ASSERT_EQ(r.surfaces.size(), 2u);
  const AccuracyCompleteness& floor = r.surfaces[0];
  const AccuracyCompleteness& slab = r.surfaces[1];
  EXPECT_EQ(floor.surface, "floor");
  EXPECT_EQ(slab.surface, "slab");
  // Visible: the floor's half y > 2 (200 x 100 samples) and the slab's top (200 x 100);
  // the slab's sides and bottom and the floor under it are hidden.
  EXPECT_EQ(floor.samples, 20000);
  EXPECT_EQ(slab.samples, 20000);
  EXPECT_EQ(r.all.samples, 40000);
  // Sample columns x = 0.01 + 0.02 i, the cloud's last column at x = 1.99, 5 mm off
  // in y: columns i < 100 are within 2 cm, i = 101 (4.03 cm) within 5, i = 103 (8.02 cm) within 10.
  ASSERT_EQ(floor.completeness.size(), 3u);
  EXPECT_NEAR(floor.completeness[0], 100.0 / 200, 1e-12);
  EXPECT_NEAR(floor.completeness[1], 102.0 / 200, 1e-12);
  EXPECT_NEAR(floor.completeness[2], 104.0 / 200, 1e-12);
  EXPECT_EQ(slab.completeness[2], 0.0);
  EXPECT_NEAR(r.all.completeness[0], 10000.0 / 40000, 1e-12);
  // Accuracy: 10,000 points on the floor, 1,000 at 0.3 m (nearest: the floor).
  EXPECT_EQ(floor.points, 11000);
  EXPECT_EQ(slab.points, 0);
  EXPECT_NEAR(r.all.accuracy_mean_m, 1000 * 0.3 / 11000, 1e-9);
  EXPECT_NEAR(r.all.accuracy_p95_m, 0.3, 1e-9);  // the top 9 % are the outliers
  EXPECT_NEAR(r.all.accuracy[0], 10000.0 / 11000, 1e-12);
  EXPECT_NEAR(r.all.accuracy[2], 10000.0 / 11000, 1e-12);
  const nlohmann::json j = r.ToJson();
  EXPECT_NEAR(j["all"]["completeness"]["5cm"].get<double>(), 10200.0 / 40000, 1e-12);
  EXPECT_NEAR(j["surfaces"][0]["accuracy_p95_m"].get<double>(), 0.3, 1e-9);
}

TEST(EvalMapAccuracyCompleteness, DistanceLimitAndNoViewsLeaveNoSamples) {
  SurfaceCompletenessOptions far;
  far.max_view_distance_m = 3.0;  // the slab top is 3.9 m below the camera, the floor 5+
  EXPECT_EQ(MeasureAccuracyCompleteness(HalfFloorCloud(0), SlabScene(), {LookingDown()}, far).all.samples, 0);
  const SurfaceCompletenessReport none =
      MeasureAccuracyCompleteness(HalfFloorCloud(0), SlabScene(), {}, SurfaceCompletenessOptions{});
  EXPECT_EQ(none.all.samples, 0);
  EXPECT_EQ(none.all.completeness[0], 0.0);
  EXPECT_EQ(none.all.points, 10000);
  EXPECT_NEAR(none.all.accuracy_p95_m, 0.0, 1e-12);
  // An empty cloud completes nothing of what is seen.
  const SurfaceCompletenessReport empty =
      MeasureAccuracyCompleteness({}, SlabScene(), {LookingDown()}, SurfaceCompletenessOptions{});
  EXPECT_EQ(empty.all.samples, 40000);
  EXPECT_EQ(empty.all.completeness[2], 0.0);
}

TEST(EvalMapAccuracyCompleteness, BadOptionsAreInputErrors) {
  SurfaceCompletenessOptions o;
  o.sample_spacing_m = 0;
  EXPECT_THROW(MeasureAccuracyCompleteness({}, SlabScene(), {}, o), InputError);
  o = SurfaceCompletenessOptions{};
  o.thresholds_m.clear();
  EXPECT_THROW(MeasureAccuracyCompleteness({}, SlabScene(), {}, o), InputError);
  SurfaceView bad = LookingDown();
  bad.camera.width = 0;
  EXPECT_THROW(MeasureAccuracyCompleteness({}, SlabScene(), {bad}, SurfaceCompletenessOptions{}), InputError);
}

}  // namespace
}  // namespace dnd
