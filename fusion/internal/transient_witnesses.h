#pragma once
// The transient test's look-ups of other views (fusion/transient_removal.h): where a
// world sample falls in a view, which views can vote on a sample, and which views
// witness a whole view. Each look-up goes through a ViewGrid, so that its cost is
// bounded by the views listed near the sample, not by the run's length.
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "fusion/internal/view_grid.h"
#include "fusion/transient_removal.h"

namespace dnd::internal {

// The cell of `view` where `point_in_world` projects, with its z-depth there; false
// when it falls behind the camera or outside the image.
bool ProjectToCell(const TransientView& view, const Eigen::Vector3d& point_in_world, int* cx, int* cy, double* z);

// The world point of a cell's centre reading (z-depth `depth` along the pixel's ray).
Eigen::Vector3d CellPointInWorld(const TransientView& view, const Rigid3d& world_from_cam, int cx, int cy,
                                 float depth);

// The depth up to which a view can vote: a sample deeper than its farthest reading
// widened by the support tolerance is neither seen through nor supported by it.
double VotingDepth(const TransientView& view, const TransientTestOptions& options);

// The grid of the views' voting volumes (each view's frustum up to its VotingDepth)
// over `bounds`, with options.index_cell_m and options.max_cell_views.
ViewGrid MakeVotingGrid(const std::vector<TransientView>& views, const Eigen::AlignedBox3d& bounds,
                        const TransientTestOptions& options);

// The samples of a view that its witnesses are chosen on: every 8th cell's centre
// reading in each direction, in world coordinates.
std::vector<Eigen::Vector3d> OverlapSamples(const TransientView& view);

// Up to options.max_witnesses views that see at least options.min_overlap of view
// i's OverlapSamples within their VotingDepth (`voting_depths`, per view), evenly
// spread over the overlapping views in recording order. With `grid` (a MakeVotingGrid
// over boxes holding the samples) only the views it lists at the samples are
// considered, at the largest stride of the samples' cubes: the same choice as
// without a grid (every view considered) where no cube is strided.
std::vector<int> ChooseWitnesses(const std::vector<TransientView>& views, int i, const TransientTestOptions& options,
                                 const std::vector<double>& voting_depths, const ViewGrid* grid);

}  // namespace dnd::internal
