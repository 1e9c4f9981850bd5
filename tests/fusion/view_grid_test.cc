// The transient test's spatial look-up of views (fusion/internal/view_grid.h,
// transient_witnesses.h) on a synthetic camera layout: a 6 x 6 lattice of camera
// positions 1.5 m apart, four headings each, every pixel reading 3 m. The grid must
// list every view that can vote on a point and no view far from it, and the
// witnesses chosen through it must be those the exhaustive choice (every view
// asked) makes.
#include <algorithm>
#include <cmath>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "core/error.h"
#include "fusion/internal/transient_witnesses.h"
#include "fusion/internal/view_grid.h"
#include "fusion/transient_removal.h"

namespace dnd {
namespace {

constexpr int kWidth = 80, kHeight = 60;
constexpr double kReading = 3.0;  // m, every pixel of every view

std::vector<TransientView> Lattice(const TransientTestOptions& options) {
  const Camera camera = Camera::Pinhole(kWidth, kHeight, 60, 60, 40, 30);
  const cv::Mat depth(kHeight, kWidth, CV_32FC1, cv::Scalar(kReading));
  std::vector<TransientView> views;
  for (int ix = 0; ix < 6; ++ix)
    for (int iz = 0; iz < 6; ++iz)
      for (int heading = 0; heading < 4; ++heading) {
        const Eigen::Vector3d centre(1.5 * ix, 0.0, 1.5 * iz);
        const Eigen::Quaterniond world_from_cam_rotation(Eigen::AngleAxisd(heading * M_PI / 2, Eigen::Vector3d::UnitY()));
        const Eigen::Quaterniond cam_from_world_rotation = world_from_cam_rotation.inverse();
        const Rigid3d cam_from_world(cam_from_world_rotation, -(cam_from_world_rotation * centre));
        views.push_back(MakeTransientView(camera, cam_from_world, depth, options));
      }
  return views;
}

// How far from its centre a view's frustum reaches at z-depth `depth`: its corner
// ray, through the image widened by `margin` on each side (the grid's 0.25).
double Reach(double depth, double margin) {
  const double x = ((1 + margin) * kWidth - 40) / 60.0, y = ((1 + margin) * kHeight - 30) / 60.0;
  return depth * std::sqrt(1 + x * x + y * y);
}

Eigen::Vector3d Centre(const TransientView& view) { return view.cam_from_world.Inverse().translation; }

// Whether `view` can vote on `x`: it projects into the image no deeper than the view's voting depth.
bool CanVote(const TransientView& view, const Eigen::Vector3d& x, const TransientTestOptions& options) {
  int cx, cy;
  double z;
  return internal::ProjectToCell(view, x, &cx, &cy, &z) && z <= internal::VotingDepth(view, options);
}

TEST(ViewGrid, ListsTheViewsThatSeeAPointAndNotFarOnes) {
  const TransientTestOptions options;
  const std::vector<TransientView> views = Lattice(options);
  ASSERT_NEAR(internal::VotingDepth(views[0], options), kReading * (1 + options.support_tolerance), 1e-6);
  const Eigen::AlignedBox3d bounds(Eigen::Vector3d(-4, -2, -4), Eigen::Vector3d(12, 2, 12));
  const internal::ViewGrid grid = internal::MakeVotingGrid(views, bounds, options);
  // View 0 stands at the origin looking along +z: a point 2 m ahead of it.
  const Eigen::Vector3d ahead(0.1, 0.2, 2.0);
  ASSERT_TRUE(CanVote(views[0], ahead, options));
  const internal::ViewList listed = grid.Views(grid.CellOf(ahead));
  EXPECT_EQ(grid.Stride(grid.CellOf(ahead)), 1);
  std::vector<int> listed_views(listed.begin(), listed.end());
  int can_vote = 0;
  for (int v = 0; v < static_cast<int>(views.size()); ++v) {
    const bool in_list = std::count(listed_views.begin(), listed_views.end(), v) > 0;
    if (CanVote(views[v], ahead, options)) {
      ++can_vote;
      EXPECT_TRUE(in_list) << "view " << v << " sees the point but is not listed";
    }
    // Beyond the frustum's reach plus the cube's diagonal no volume touches the cube.
    const double distance = (Centre(views[v]) - ahead).norm();
    if (distance > Reach(internal::VotingDepth(views[v], options), 0.25) + std::sqrt(3.0) * grid.cell_m())
      EXPECT_FALSE(in_list) << "view " << v << " is " << distance << " m away and listed";
  }
  EXPECT_GE(can_vote, 4);
  EXPECT_LT(static_cast<int>(listed_views.size()), static_cast<int>(views.size()) / 2);
  EXPECT_TRUE(std::is_sorted(listed_views.begin(), listed_views.end()));
  EXPECT_EQ(grid.CellOf(Eigen::Vector3d(50, 0, 0)), -1);
  EXPECT_EQ(grid.Views(-1).size(), 0);
}

// The lattice's views, their voting depths, and the grid over their overlap samples.
struct GridCase {
  std::vector<TransientView> views;
  std::vector<double> depths;
  internal::ViewGrid grid;
};

GridCase MakeGridCase(const TransientTestOptions& options) {
  std::vector<TransientView> views = Lattice(options);
  std::vector<double> depths;
  Eigen::AlignedBox3d bounds;
  for (const TransientView& v : views) {
    depths.push_back(internal::VotingDepth(v, options));
    for (const Eigen::Vector3d& x : internal::OverlapSamples(v)) bounds.extend(x);
  }
  internal::ViewGrid grid = internal::MakeVotingGrid(views, bounds, options);
  return GridCase{std::move(views), std::move(depths), std::move(grid)};
}

TEST(ViewGrid, WitnessesThroughTheGridEqualTheExhaustiveChoice) {
  TransientTestOptions options;
  options.max_witnesses = 6;
  const GridCase c = MakeGridCase(options);
  const std::vector<TransientView>& views = c.views;
  const std::vector<double>& depths = c.depths;
  const internal::ViewGrid& grid = c.grid;
  int with_witnesses = 0;
  for (int i = 0; i < static_cast<int>(views.size()); ++i) {
    const std::vector<int> exhaustive = internal::ChooseWitnesses(views, i, options, depths, nullptr);
    const std::vector<int> indexed = internal::ChooseWitnesses(views, i, options, depths, &grid);
    EXPECT_EQ(indexed, exhaustive) << "view " << i;
    with_witnesses += !indexed.empty();
    // A witness sees some of the view's readings (3 m deep in its image) within its own reach.
    for (int j : indexed)
      EXPECT_LT((Centre(views[j]) - Centre(views[i])).norm(), Reach(kReading, 0) + Reach(depths[j], 0.25)) << i << j;
  }
  EXPECT_GT(with_witnesses, static_cast<int>(views.size()) / 2);
}

TEST(ViewGrid, CappedCubesKeepANestedEvenSubset) {
  TransientTestOptions options;
  options.max_cell_views = 4;
  options.max_witnesses = 64;  // every overlapping view
  const GridCase c = MakeGridCase(options);
  const std::vector<TransientView>& views = c.views;
  const std::vector<double>& depths = c.depths;
  const internal::ViewGrid& grid = c.grid;
  int strided = 0;
  for (int i = 0; i < static_cast<int>(views.size()); ++i) {
    for (const Eigen::Vector3d& x : internal::OverlapSamples(views[i])) {
      const int cell = grid.CellOf(x);
      ASSERT_GE(cell, 0);
      const int stride = grid.Stride(cell);
      strided += stride > 1;
      EXPECT_LE(grid.Views(cell).size(), options.max_cell_views);
      for (int v : grid.Views(cell)) EXPECT_EQ(v % stride, 0);
    }
    // Through capped cubes: overlapping views still, a subset of the exhaustive ones.
    const std::vector<int> all = internal::ChooseWitnesses(views, i, options, depths, nullptr);
    for (int j : internal::ChooseWitnesses(views, i, options, depths, &grid))
      EXPECT_TRUE(std::count(all.begin(), all.end(), j)) << i << " " << j;
  }
  EXPECT_GT(strided, 0);
}

TEST(ViewGrid, RefusesBadCellsAndCaps) {
  EXPECT_THROW(internal::ViewGrid({}, Eigen::AlignedBox3d(), 0.0, 4), InputError);
  EXPECT_THROW(internal::ViewGrid({}, Eigen::AlignedBox3d(), 1.0, 0), InputError);
  const internal::ViewGrid empty({}, Eigen::AlignedBox3d(), 1.0, 4);
  EXPECT_EQ(empty.CellOf(Eigen::Vector3d::Zero()), -1);
}

}  // namespace
}  // namespace dnd
