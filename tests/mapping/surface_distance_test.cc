// Map points' distance to the analytic surfaces of scene.json: known answers on a
// box and a rectangle, quantiles of known distances, malformed scenes refused.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "core/error.h"
#include "mapping/surface_distance.h"

namespace dnd {
namespace {

// One floor rectangle (z = 0 over [0, 4] x [0, 4]) and a pillar box [1, 2] x [1, 2] x [0, 3].
nlohmann::json TinyScene() {
  return nlohmann::json::parse(R"({
    "planes": [{"name": "floor", "axis": 2, "offset": 0.0, "min": [0, 0, 0], "max": [4, 4, 0], "normal": [0, 0, 1]}],
    "boxes": [{"name": "pillar", "min": [1, 1, 0], "max": [2, 2, 3]}]
  })");
}

TEST(SurfaceDistance, PointsOnAndOffABoxFace) {
  const AnalyticScene scene = AnalyticScene::FromJson(TinyScene());
  ASSERT_EQ(scene.planes.size(), 1u);
  ASSERT_EQ(scene.boxes.size(), 1u);
  EXPECT_NEAR(scene.DistanceToSurface({2.0, 1.5, 1.5}), 0.0, 1e-12);  // on the +x face
  EXPECT_NEAR(scene.DistanceToSurface({2.1, 1.5, 1.5}), 0.1, 1e-12);  // 0.1 m in front of it
  EXPECT_NEAR(scene.DistanceToSurface({1.9, 1.5, 1.5}), 0.1, 1e-12);  // 0.1 m inside the solid
  EXPECT_NEAR(scene.DistanceToSurface({2.1, 2.1, 1.5}), std::sqrt(0.02), 1e-12);  // beyond an edge
  EXPECT_NEAR(scene.DistanceToSurface({1.5, 1.5, 3.25}), 0.25, 1e-12);  // above its top
}

TEST(SurfaceDistance, PointsOverAndBesideARectangle) {
  const AnalyticScene scene = AnalyticScene::FromJson(TinyScene());
  EXPECT_NEAR(scene.DistanceToSurface({3.0, 3.0, 0.0}), 0.0, 1e-12);
  EXPECT_NEAR(scene.DistanceToSurface({3.0, 3.0, 0.1}), 0.1, 1e-12);
  EXPECT_NEAR(scene.DistanceToSurface({3.0, 3.0, -0.1}), 0.1, 1e-12);    // below the floor
  EXPECT_NEAR(scene.DistanceToSurface({4.3, 3.0, 0.4}), 0.5, 1e-12);     // beyond its edge: 0.3, 0.4
  AnalyticScene empty;
  EXPECT_EQ(empty.DistanceToSurface({0, 0, 0}), std::numeric_limits<double>::infinity());
}

TEST(SurfaceDistance, StatisticsOfKnownDistances) {
  const AnalyticScene scene = AnalyticScene::FromJson(TinyScene());
  // Nine points above the floor at 0.005, 0.010, ..., 0.045 m and one at 1 m.
  std::vector<Eigen::Vector3d> points;
  for (int i = 1; i <= 9; ++i) points.emplace_back(3.5, 3.5, 0.005 * i);
  points.emplace_back(3.5, 3.5, 1.0);
  const SurfaceDistanceStats stats = MeasureSurfaceDistance(points, scene);
  EXPECT_EQ(stats.points, 10);
  EXPECT_NEAR(stats.median_m, 0.025, 1e-12);  // 5th of 10 (nearest rank)
  EXPECT_NEAR(stats.p90_m, 0.045, 1e-12);     // 9th of 10
  EXPECT_NEAR(stats.mean_m, (0.005 * 45 + 1.0) / 10, 1e-12);
  EXPECT_NEAR(stats.within_1cm, 0.2, 1e-12);
  EXPECT_NEAR(stats.within_5cm, 0.9, 1e-12);
  EXPECT_EQ(MeasureSurfaceDistance(std::vector<Eigen::Vector3d>{}, scene).points, 0);
}

TEST(SurfaceDistance, MapSparseAndDensePointsSeparately) {
  const AnalyticScene scene = AnalyticScene::FromJson(TinyScene());
  MapBundle map;
  for (float z : {0.0f, 0.02f, 0.04f}) {
    MapPoint p;
    p.point_in_world = Eigen::Vector3f(3.5f, 0.5f, z);
    map.points.push_back(p);
  }
  MapSurfaceDistance result = MeasureSurfaceDistance(map, scene);
  EXPECT_FALSE(result.has_dense);
  EXPECT_NEAR(result.sparse.median_m, 0.02, 1e-6);
  EXPECT_FALSE(result.ToJson().contains("dense"));
  DensePoint d;
  d.point_in_world = Eigen::Vector3f(2.3f, 1.5f, 1.0f);  // 0.3 m off the pillar
  d.normal = Eigen::Vector3f(1, 0, 0);
  d.color.setZero();
  map.dense.push_back(d);
  result = MeasureSurfaceDistance(map, scene);
  ASSERT_TRUE(result.has_dense);
  EXPECT_NEAR(result.dense.median_m, 0.3, 1e-6);
  EXPECT_NEAR(result.ToJson()["dense"]["median_m"].get<double>(), 0.3, 1e-6);
  EXPECT_NE(result.ToMarkdown().find("| dense | 1 |"), std::string::npos);
}

TEST(SurfaceDistance, MalformedScenesAreInputErrors) {
  EXPECT_THROW(AnalyticScene::FromJson(nlohmann::json::parse(R"({"planes": []})")), InputError);
  EXPECT_THROW(AnalyticScene::FromJson(nlohmann::json::parse(R"({"planes": [], "boxes": [{"min": [0, 0], "max": [1, 1, 1]}]})")),
               InputError);
  EXPECT_THROW(AnalyticScene::FromJson(nlohmann::json::parse(R"({"planes": [{"axis": 3, "min": [0,0,0], "max": [1,1,0]}], "boxes": []})")),
               InputError);
  EXPECT_THROW(AnalyticScene::FromJson(nlohmann::json::parse(R"({"planes": [], "boxes": [{"min": [0, 0, 2], "max": [1, 1, 1]}]})")),
               InputError);
  EXPECT_THROW(AnalyticScene::Load("/nonexistent/scene.json"), InputError);
}

}  // namespace
}  // namespace dnd
