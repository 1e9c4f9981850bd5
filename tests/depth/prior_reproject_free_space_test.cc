// The prior's free-space test (depth/internal/free_space_grid.h): a textured wall
// mapped by views whose rays an untextured pillar stopped, and a map without a single
// pillar point. From behind the pillar the query must not see the wall through it,
// and must still see the wall where nothing stands in front of it.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "core/error.h"
#include "depth/internal/free_space_grid.h"
#include "depth/reproject_map.h"

namespace dnd {
namespace {

const Camera& TestCamera() {
  static const Camera camera = Camera::Pinhole(320, 240, 250, 250, 159.5, 119.5);
  return camera;
}

// A camera at `center` looking along +z (world y down, as the camera's).
Rigid3d LookAlongZFrom(const Eigen::Vector3d& center) {
  return Rigid3d::FromMatrix(Eigen::Matrix3d::Identity(), -center);
}

struct Box {
  Eigen::Vector3d min, max;
};

// The pillar: 0.6 m square, floor to ceiling, 2.7-3.3 m ahead of the query.
const Box kPillar{{-0.3, -3, 2.7}, {0.3, 3, 3.3}};
constexpr double kWallZ = 6.0;

// Whether the segment from `from` to `to` passes through `box` (slabs).
bool SegmentHitsBox(const Eigen::Vector3d& from, const Eigen::Vector3d& to, const Box& box) {
  double t0 = 0, t1 = 1;
  const Eigen::Vector3d d = to - from;
  for (int a = 0; a < 3; ++a) {
    if (std::abs(d[a]) < 1e-12) {
      if (from[a] < box.min[a] || from[a] > box.max[a]) return false;
      continue;
    }
    double s0 = (box.min[a] - from[a]) / d[a], s1 = (box.max[a] - from[a]) / d[a];
    if (s0 > s1) std::swap(s0, s1);
    t0 = std::max(t0, s0), t1 = std::min(t1, s1);
  }
  return t0 < t1;
}

// A wall at z = kWallZ (dense points every 5 cm, as MVS fuses them) mapped by six
// views on the line z = -1, 1 m behind the query's position (so that their
// frustums cover the space the query looks through): each wall point lists the
// views that see it in their image and past the pillar; points nobody sees are not
// in the map, nor is any point of the pillar (it had no texture).
MapBundle WallMappedPastAnUntexturedPillar() {
  MapBundle map;
  map.cameras["cam"] = TestCamera();
  std::vector<Eigen::Vector3d> centers;
  for (double x : {-2.0, -1.2, -0.4, 0.4, 1.2, 2.0}) {
    MapImage image;
    image.name = "db" + std::to_string(map.images.size()) + ".png";
    image.camera_id = "cam";
    image.cam_from_world = LookAlongZFrom({x, 0, -1});
    image.descriptors = cv::Mat::zeros(0, 128, CV_8U);
    map.images.push_back(image);
    centers.emplace_back(x, 0, -1);
  }
  for (double x = -3; x <= 3 + 1e-9; x += 0.05)
    for (double y = -1.5; y <= 1.5 + 1e-9; y += 0.05) {
      DensePoint p;
      p.point_in_world = Eigen::Vector3f(x, y, kWallZ);
      p.normal = Eigen::Vector3f(0, 0, -1);
      p.color << 100, 150, 200;
      for (size_t k = 0; k < centers.size(); ++k) {
        const Eigen::Vector2d pixel = TestCamera().ImgFromCam(p.point_in_world.cast<double>() - centers[k]);
        const bool in_image = pixel.x() >= 0 && pixel.y() >= 0 && pixel.x() <= 319 && pixel.y() <= 239;
        if (in_image && !SegmentHitsBox(centers[k], p.point_in_world.cast<double>(), kPillar))
          p.views.push_back(static_cast<uint32_t>(k));
      }
      if (!p.views.empty()) map.dense.push_back(p);
    }
  return map;
}

// Pixels with depth within `tolerance` of `depth`, over columns [u0, u1) and the
// rows the wall spans from the origin (|y| <= 1.5 m at 6 m: rows 58-181).
int PixelsAtDepth(const cv::Mat& depth, int u0, int u1, double expected, double tolerance) {
  int count = 0;
  for (int v = 60; v < 180; ++v)
    for (int u = u0; u < u1; ++u) count += std::abs(depth.at<float>(v, u) - expected) < tolerance;
  return count;
}

TEST(PriorFreeSpace, WallIsNotDrawnThroughAnUntexturedPillar) {
  const MapBundle map = WallMappedPastAnUntexturedPillar();
  const MapReprojector reprojector(map);
  ASSERT_TRUE(reprojector.has_free_space());
  // The default leaves the test off (it costs a reprojection ~2x and did not improve
  // `dnd query`): the default draws what the test-off options do.
  ReprojectOptions off, on;
  off.test_free_space = false;
  on.test_free_space = true;
  const SparsePrior without = reprojector.Reproject(TestCamera(), Rigid3d(), off);
  const SparsePrior with = reprojector.Reproject(TestCamera(), Rigid3d(), on);
  EXPECT_EQ(cv::countNonZero(reprojector.Reproject(TestCamera(), Rigid3d()).depth != without.depth), 0);
  // The pillar covers |u - 159.5| < 250 * 0.3 / 3.3 = 22.7 px at its back face.
  const int pillar_u0 = 140, pillar_u1 = 180, pillar_pixels = (pillar_u1 - pillar_u0) * 120;
  // Without the test the wall behind the pillar is drawn: nothing in the map is in front of it.
  EXPECT_GT(PixelsAtDepth(without.depth, pillar_u0, pillar_u1, kWallZ, 0.01), 0.9 * pillar_pixels);
  EXPECT_LT(PixelsAtDepth(with.depth, pillar_u0, pillar_u1, kWallZ, 0.01), 0.02 * pillar_pixels);
  EXPECT_GT(with.stats.withheld_px, 0.9 * pillar_pixels);
  // Beside the pillar (its silhouette reaches 250 * 0.3 / 2.7 = 27.8 px from the
  // centre; 12 px more for the splats and the voxels) the wall is still drawn.
  // The wall spans u in [34.5, 284.5].
  for (const auto& [u0, u1] : {std::pair{40, 120}, std::pair{200, 280}}) {
    const int drawn_without = PixelsAtDepth(without.depth, u0, u1, kWallZ, 0.01);
    EXPECT_GT(drawn_without, 0.9 * (u1 - u0) * 120);
    EXPECT_GE(PixelsAtDepth(with.depth, u0, u1, kWallZ, 0.01), 0.98 * drawn_without);
  }
  // Nothing else changes: what is drawn is the same depth as without the test.
  cv::Mat differs = (with.depth != without.depth) & (with.depth > 0);
  EXPECT_EQ(cv::countNonZero(differs), 0);
}

TEST(PriorFreeSpace, GridCarvesTheObservingRaysOnly) {
  const MapBundle map = WallMappedPastAnUntexturedPillar();
  const internal::FreeSpaceGrid grid(map);
  ASSERT_FALSE(grid.empty());
  EXPECT_DOUBLE_EQ(grid.voxel_size(), internal::FreeSpaceGrid::kVoxelSize);
  EXPECT_TRUE(grid.IsFree({-1.0, 0.0, 3.0}));    // between a view and the wall
  EXPECT_TRUE(grid.IsFree({0.05, 0.05, 4.5}));   // behind the pillar, seen from the side
  EXPECT_FALSE(grid.IsFree({0.05, 0.05, 3.0}));  // inside the pillar
  EXPECT_FALSE(grid.IsFree({0.0, 0.0, 7.0}));    // behind the wall
  const internal::UnseenTest test;
  EXPECT_TRUE(grid.CrossesUnseen({0, 0, 0}, {0.05, 0.05, kWallZ}, test));
  EXPECT_FALSE(grid.CrossesUnseen({0, 0, 0}, {2.0, 0.05, kWallZ}, test));
  // A run shorter than min_unseen does not block: the pillar (0.6 m deep) and the
  // shadow it casts in the mapping views leave less than 3 m unseen on that ray.
  internal::UnseenTest thick = test;
  thick.min_unseen = 3.0;
  EXPECT_FALSE(grid.CrossesUnseen({0, 0, 0}, {0.05, 0.05, kWallZ}, thick));
  // Nor does unseen space before the first carved voxel: a query standing inside
  // the pillar sees the wall (there is nothing to say it cannot).
  EXPECT_FALSE(grid.CrossesUnseen({0.05, 0.05, 3.0}, {0.05, 0.05, kWallZ}, test));
}

TEST(PriorFreeSpace, MapWithoutObservationsCarvesNothing) {
  MapBundle map = WallMappedPastAnUntexturedPillar();
  for (DensePoint& p : map.dense) p.views.clear();
  const MapReprojector reprojector(map);
  EXPECT_FALSE(reprojector.has_free_space());
  EXPECT_TRUE(internal::FreeSpaceGrid(map).empty());
  // Sensor-depth clouds keep their prior: the wall shows through (nothing knows better).
  ReprojectOptions on;
  on.test_free_space = true;
  const SparsePrior prior = reprojector.Reproject(TestCamera(), Rigid3d(), on);
  EXPECT_GT(PixelsAtDepth(prior.depth, 140, 180, kWallZ, 0.01), 0.9 * 40 * 120);
  EXPECT_EQ(prior.stats.withheld_px, 0);
}

TEST(PriorFreeSpace, InvalidOptionsThrow) {
  ReprojectOptions options;
  options.free_space_margin = -0.1;
  std::string why;
  EXPECT_FALSE(options.Check(&why));
  EXPECT_NE(why.find("free_space_margin"), std::string::npos);
  options = ReprojectOptions();
  options.free_space_min_unseen = 0;
  EXPECT_FALSE(options.Check(&why));
  const MapBundle map = WallMappedPastAnUntexturedPillar();
  EXPECT_THROW(MapReprojector(map).Reproject(TestCamera(), Rigid3d(), options), InputError);
}

}  // namespace
}  // namespace dnd
