#pragma once
// Transient removal without masks: what moved during a recording, found from the
// recording's own posed depth maps (free-space voting, in the spirit of ReFusion,
// Palazzolo et al. IROS 2019, and Removert, Kim & Kim IROS 2020).
//
// A 3D sample X (a pixel of one view lifted with its depth, or a map point) is put
// to the other views ("witnesses") of the recording. A witness that looks through
// X's position and measures a clearly farther surface saw that space empty: it
// votes X out (seen through). A witness that measures a surface at X's depth
// supports X. A witness that measures something nearer is occluded there and says
// nothing. X is transient when enough witnesses saw through it and they are a large
// enough share of those that said anything: a person who walked by is seen through
// by the views taken after they left; a wall is seen through by nobody except where
// depth noise or a silhouette pixel disagrees, which the share absorbs.
//
// Witness depth is kept at a reduced resolution (cells of `cell_px`^2 pixels) as the
// nearest and the farthest valid reading of each cell, so that memory stays small
// for long recordings and the test is conservative at depth edges: a witness
// sees through X only when even the nearest reading of its cell is farther.
//
// Frames and units: depth maps are z-depth in metres in each view's camera (0 =
// invalid); poses are cam_from_world; pixels follow the OpenCV convention and go
// through the camera model (distortion included).
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/rigid3.h"

namespace dnd {

struct TransientTestOptions {
  // Witness depth and the per-pixel test run on cells of this size; 0 = the image
  // width / 160 (4 px at 640x480, 2 px at 320x240), at least 2.
  int cell_px = 0;
  // Witnesses per view for the per-pixel test: views whose frustum overlaps the
  // view's, spread evenly over the recording's order (so that the moments after a
  // person left are among them, not only the neighbouring frames where they still
  // stand).
  int max_witnesses = 24;
  // Share of a view's sampled points a witness must see, each no deeper than the
  // witness's farthest reading (a witness cannot vote deeper than it measured).
  double min_overlap = 0.1;
  // A witness sees through X at depth z when its cell's nearest reading is farther
  // than z * (1 + seen_through_margin) + seen_through_margin_m.
  double seen_through_margin = 0.08;
  double seen_through_margin_m = 0.05;
  // A witness supports X when X's depth lies within the cell's readings widened by
  // this relative tolerance.
  double support_tolerance = 0.03;
  // X is transient with at least min_seen_through such witnesses making up at least
  // min_seen_through_share of the witnesses that saw through or supported it.
  int min_seen_through = 2;
  double min_seen_through_share = 0.35;
  double min_depth_m = 0.1, max_depth_m = 10.0;  // readings outside are invalid
  // Masks: transient regions smaller than this many pixels (counted in cells) are
  // dropped (isolated noise), then the full-resolution mask is grown by grow_px
  // pixels (silhouette pixels mix the person and the background); -1 = the cell size.
  int min_region_px = 64;
  int grow_px = -1;
  // The views a sample is put to are looked up in a grid of cubes of index_cell_m
  // over the samples (fusion/internal/view_grid.h), not asked one by one: a long run's
  // test would grow with the square of its length. A cube seen by more than
  // max_cell_views views keeps an evenly spread subset of them (every 2nd, 4th, ...
  // view of the run), so that a dense run of one venue costs per sample no more
  // than max_cell_views votes. Below the cap the votes are those of every view.
  double index_cell_m = 1.0;
  int max_cell_views = 256;
  bool Check(std::string* why) const;
};

// One view of the recording at the test's resolution. Build with MakeTransientView
// from the full-resolution depth (which need not be kept).
struct TransientView {
  Camera camera;  // full-resolution camera (the depth map's size)
  Rigid3d cam_from_world;
  int cell_px = 4;  // TransientCellPx of the camera's width
  cv::Mat near;    // CV_32FC1 per cell: nearest valid reading, 0 = none
  cv::Mat far;     // CV_32FC1 per cell: farthest valid reading, 0 = none
  cv::Mat centre;  // CV_32FC1 per cell: the reading at the cell's centre pixel, 0 = none
};

// The cell size the test uses for images `width` pixels wide.
int TransientCellPx(const TransientTestOptions& options, int width);

// Throws InputError when `depth` is not CV_32FC1 of the camera's size.
TransientView MakeTransientView(const Camera& camera, const Rigid3d& cam_from_world, const cv::Mat& depth,
                                const TransientTestOptions& options);

struct TransientPixelsResult {
  // Per view, CV_8UC1 at the cell resolution: 255 = transient cell (after the region
  // filter). FullResolutionMask turns one into a pixel mask.
  std::vector<cv::Mat> cell_masks;
  std::vector<std::vector<int>> witnesses;  // per view, the witness views used
  int64_t tested_cells = 0;     // cells with a centre reading
  int64_t transient_cells = 0;  // after the region filter
  double seconds = 0.0;
  std::string Summary() const;  // one line
};

// The per-pixel test: which cells of each view show something that other views
// saw through. Same input -> same output (runs on the TBB pool).
TransientPixelsResult FindTransientPixels(const std::vector<TransientView>& views,
                                          const TransientTestOptions& options);

// The cell mask of a view at full resolution (`width` x `height`), grown by
// options.grow_px: CV_8UC1, 255 = transient.
cv::Mat FullResolutionMask(const cv::Mat& cell_mask, int width, int height, const TransientTestOptions& options);

struct TransientPointVotes {
  int seen_through = 0;
  int support = 0;
};

// The point test: votes of every view for each point (of an evenly spread subset of
// them where more than options.max_cell_views views see the point's cube). Views
// where the point is outside the image or behind the camera do not vote.
std::vector<TransientPointVotes> VoteOnPoints(const std::vector<TransientView>& views,
                                              const std::vector<Eigen::Vector3f>& points_in_world,
                                              const TransientTestOptions& options);

// Whether votes make a sample transient under `options`.
bool IsTransient(const TransientPointVotes& votes, const TransientTestOptions& options);

}  // namespace dnd
