// MapReprojector over the dense cloud's blocks (ReprojectOptions::cull_blocks,
// lod_points_per_px): culling by view is exact, levels of detail keep the prior within a
// bound, blocks outside the view are skipped, and a cloud changed after its index
// was built is still projected right.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "depth/reproject_map.h"

namespace dnd {
namespace {

Camera TestCamera() { return Camera::Pinhole(160, 120, 100, 100, 79.5, 59.5); }

// Inside a closed box room 8 x 8 x 3 m (the camera at its middle, 1.5 m up, looking
// along +y): every face sampled every `step` metres, with jitter, so most of the
// cloud is behind or beside the camera.
MapBundle BoxRoom(double step, uint32_t seed) {
  MapBundle map;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> jitter(-0.2 * step, 0.2 * step);
  auto add = [&](const Eigen::Vector3d& p) {
    DensePoint point;
    point.point_in_world = p.cast<float>();
    point.normal = Eigen::Vector3f::UnitZ();
    point.color << static_cast<uint8_t>(40 * p.x() + 128), static_cast<uint8_t>(40 * p.y() + 128), 90;
    map.dense.push_back(point);
  };
  for (double a = -4; a < 4; a += step) {
    for (double b = -4; b < 4; b += step) {
      add({a + jitter(rng), b + jitter(rng), 0.0});
      add({a + jitter(rng), b + jitter(rng), 3.0});
    }
    for (double z = 0; z < 3; z += step) {
      add({a + jitter(rng), -4.0, z + jitter(rng)});
      add({a + jitter(rng), 4.0, z + jitter(rng)});
      add({-4.0, a + jitter(rng), z + jitter(rng)});
      add({4.0, a + jitter(rng), z + jitter(rng)});
    }
  }
  return map;
}

Rigid3d LookingAlongY(double yaw_deg) {
  Eigen::Matrix3d level;  // camera x = world x, camera y = -world z, camera z = world y
  level << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  const Eigen::Matrix3d R =
      level * Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Eigen::Vector3d centre(0.3, -0.5, 1.5);
  return Rigid3d::FromMatrix(R, -R * centre);
}

ReprojectOptions EveryPoint() {
  ReprojectOptions options;
  options.cull_blocks = false;
  options.lod_points_per_px = 0;
  return options;
}

// AbsRel of `prior` against `reference` over the pixels both have.
double AbsRelBetween(const SparsePrior& prior, const SparsePrior& reference) {
  double sum = 0;
  int both = 0;
  for (int i = 0; i < prior.depth.rows * prior.depth.cols; ++i) {
    const float a = prior.depth.at<float>(i), b = reference.depth.at<float>(i);
    if (a > 0 && b > 0) sum += std::abs(a - b) / b, ++both;
  }
  return both > 0 ? sum / both : 0.0;
}

TEST(PriorReprojectBlocks, CullingByViewGivesThePriorOfEveryPoint) {
  const MapBundle map = BoxRoom(0.05, 1);
  ReprojectOptions culled;
  culled.lod_points_per_px = 0;  // culling alone: exact
  const MapReprojector reprojector(map);
  for (double yaw : {0.0, 35.0, 120.0, -70.0}) {
    const SparsePrior all = reprojector.Reproject(TestCamera(), LookingAlongY(yaw), EveryPoint());
    const SparsePrior prior = reprojector.Reproject(TestCamera(), LookingAlongY(yaw), culled);
    EXPECT_EQ(cv::countNonZero(all.depth != prior.depth), 0) << "yaw " << yaw;
    EXPECT_EQ(cv::countNonZero(all.mask != prior.mask), 0) << "yaw " << yaw;
    EXPECT_GT(cv::countNonZero(prior.depth), 0.95 * 160 * 120);
    // The camera sees about a quarter of the room around it.
    EXPECT_EQ(all.stats.blocks_in_view, all.stats.blocks);
    EXPECT_LT(prior.stats.blocks_in_view, 0.5 * prior.stats.blocks) << "yaw " << yaw;
    EXPECT_LT(prior.stats.dense_drawn, 0.5 * prior.stats.dense_points) << "yaw " << yaw;
  }
}

// A wall 4.5 m ahead of LookingAlongY's camera and the floor before it, sampled
// every centimetre: at 4 m, 0.25 px apart, 16 points a pixel.
MapBundle FineWallAndFloor() {
  MapBundle map;
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> jitter(-0.002, 0.002);
  auto add = [&](const Eigen::Vector3d& p) {
    DensePoint point;
    point.point_in_world = p.cast<float>();
    point.normal = Eigen::Vector3f::UnitZ();
    point.color << 100, static_cast<uint8_t>(40 * p.x() + 128), 90;
    map.dense.push_back(point);
  };
  for (double x = -2.5; x < 2.5; x += 0.01) {
    for (double z = 0; z < 3; z += 0.01) add({x + jitter(rng), 4.0, z + jitter(rng)});
    for (double y = 0; y < 4; y += 0.01) add({x + jitter(rng), y + jitter(rng), 0.0});
  }
  return map;
}

TEST(PriorReprojectBlocks, LevelsOfDetailKeepThePriorWithinABound) {
  const MapBundle map = FineWallAndFloor();
  const MapReprojector reprojector(map);
  const SparsePrior all = reprojector.Reproject(TestCamera(), LookingAlongY(10), EveryPoint());
  // The default (0.25 points per pixel) and the default before it (1): fewer points,
  // a looser bound.
  struct Case {
    double points_per_px, max_abs_rel, min_pixels;
    int at_least_fewer;  // times fewer points drawn than every point
  };
  for (const Case& c : {Case{ReprojectOptions().lod_points_per_px, 0.003, 0.99, 10}, Case{1.0, 0.002, 0.998, 4}}) {
    ReprojectOptions options;
    options.lod_points_per_px = c.points_per_px;
    const SparsePrior prior = reprojector.Reproject(TestCamera(), LookingAlongY(10), options);
    EXPECT_LT(prior.stats.dense_drawn * c.at_least_fewer, all.stats.dense_drawn)
        << prior.stats.dense_drawn << " of " << all.stats.dense_drawn << " at " << c.points_per_px;
    EXPECT_LT(AbsRelBetween(prior, all), c.max_abs_rel) << c.points_per_px;
    EXPECT_GT(cv::countNonZero(prior.depth), c.min_pixels * cv::countNonZero(all.depth)) << c.points_per_px;
    // Deterministic: the same call, the same bytes.
    const SparsePrior again = reprojector.Reproject(TestCamera(), LookingAlongY(10), options);
    EXPECT_EQ(cv::countNonZero(again.depth != prior.depth), 0);
    EXPECT_EQ(cv::countNonZero(again.color.reshape(1) != prior.color.reshape(1)), 0);
  }
}

TEST(PriorReprojectBlocks, BlocksOutsideTheViewAreSkipped) {
  // One block in view, one behind the camera, one beside the field of view, one
  // beyond max_depth (camera at the origin looking along +z).
  MapBundle map;
  auto patch = [&](const Eigen::Vector3d& centre) {
    for (int i = 0; i < 10; ++i)
      for (int j = 0; j < 10; ++j) {
        DensePoint point;
        point.point_in_world = (centre + Eigen::Vector3d(0.01 * i, 0.01 * j, 0)).cast<float>();
        point.normal = Eigen::Vector3f::UnitZ();
        point.color << 1, 2, 3;
        map.dense.push_back(point);
      }
  };
  patch({0.0, 0.0, 3.0});    // in view
  patch({0.0, 0.0, -3.0});   // behind
  patch({10.0, 0.0, 3.0});   // beside (x/z = 3.3, the field of view reaches 0.8)
  patch({0.0, 0.0, 60.0});   // beyond max_depth 50
  const MapReprojector reprojector(map);
  const SparsePrior prior = reprojector.Reproject(TestCamera(), Rigid3d());
  EXPECT_EQ(prior.stats.blocks, 4);
  EXPECT_EQ(prior.stats.blocks_in_view, 1);
  EXPECT_EQ(prior.stats.dense_points, 400);
  EXPECT_LE(prior.stats.dense_drawn, 100);
  EXPECT_GT(cv::countNonZero(prior.depth), 0);
  const SparsePrior all = reprojector.Reproject(TestCamera(), Rigid3d(), EveryPoint());
  EXPECT_EQ(all.stats.dense_drawn, 400);
  EXPECT_EQ(cv::countNonZero(all.depth != prior.depth), 0);
}

TEST(PriorReprojectBlocks, CloudChangedAfterItsIndexIsProjectedAsItIsNow) {
  MapBundle map = BoxRoom(0.05, 3);
  map.dense_blocks = std::make_shared<const DenseBlockIndex>(SortDenseIntoBlocks(&map.dense));
  // Move every point 1 m nearer along the view: the old index's bounds would cull
  // or misplace them.
  for (DensePoint& point : map.dense) point.point_in_world.y() -= 1.0f;
  MapBundle fresh = map;
  fresh.dense_blocks.reset();
  const SparsePrior stale = MapReprojector(map).Reproject(TestCamera(), LookingAlongY(0));
  const SparsePrior rebuilt = MapReprojector(fresh).Reproject(TestCamera(), LookingAlongY(0));
  EXPECT_EQ(cv::countNonZero(stale.depth != rebuilt.depth), 0);
  EXPECT_NEAR(stale.depth.at<float>(60, 80), 3.5f, 0.05f);  // the far wall, 4.5 m -> 3.5 m from the camera
}

}  // namespace
}  // namespace dnd
