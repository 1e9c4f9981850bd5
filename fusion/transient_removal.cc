#include "fusion/transient_removal.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "core/error.h"
#include "fusion/internal/transient_witnesses.h"

namespace dnd {

namespace {

using internal::CellPointInWorld;
using internal::ProjectToCell;

int CellsAlong(int pixels, int cell_px) { return (pixels + cell_px - 1) / cell_px; }

// One witness's vote on a sample at `point_in_world`.
void Vote(const TransientView& witness, const Eigen::Vector3d& point_in_world, const TransientTestOptions& options,
          TransientPointVotes* votes) {
  int cx, cy;
  double z;
  if (!ProjectToCell(witness, point_in_world, &cx, &cy, &z)) return;
  const float near = witness.near.at<float>(cy, cx);
  if (near <= 0.f) return;  // no reading: the witness says nothing
  if (near > z * (1.0 + options.seen_through_margin) + options.seen_through_margin_m) {
    ++votes->seen_through;
    return;
  }
  const float far = witness.far.at<float>(cy, cx);
  if (z >= near * (1.0 - options.support_tolerance) && z <= far * (1.0 + options.support_tolerance))
    ++votes->support;
}

// Depth sensors read nothing in a band along some image borders (a Kinect's bottom
// rows): a mover that reaches into such a band is cut at its edge, and a
// segmenter trained on the masks would learn that people end there (and stand
// there). Each transient cell that borders cells without readings that run to the
// image border extends through them to the border.
void ExtendThroughUnreadBorders(const cv::Mat& near, cv::Mat* mask) {
  const int rows = mask->rows, cols = mask->cols;
  auto unread = [&](int r, int c) { return near.at<float>(r, c) <= 0.f; };
  auto extend = [&](int r, int c, int dr, int dc) {
    // From a transient cell (r, c), walk outwards while the cells are unread.
    int rr = r + dr, cc = c + dc;
    while (rr >= 0 && cc >= 0 && rr < rows && cc < cols && unread(rr, cc)) rr += dr, cc += dc;
    if (rr >= 0 && cc >= 0 && rr < rows && cc < cols) return;  // a reading before the border
    for (int k = 1;; ++k) {
      const int r2 = r + k * dr, c2 = c + k * dc;
      if (r2 < 0 || c2 < 0 || r2 >= rows || c2 >= cols) break;
      mask->at<uint8_t>(r2, c2) = 255;
    }
  };
  const cv::Mat seed = mask->clone();
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c) {
      if (!seed.at<uint8_t>(r, c)) continue;
      extend(r, c, 1, 0);
      extend(r, c, -1, 0);
      extend(r, c, 0, 1);
      extend(r, c, 0, -1);
    }
}

}  // namespace

bool TransientTestOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (cell_px < 0 || cell_px > 32) return fail("cell_px must be in [0, 32] (0 = from the image width)");
  if (max_witnesses < 2) return fail("max_witnesses must be at least 2");
  if (!(min_overlap >= 0 && min_overlap <= 1)) return fail("min_overlap must be in [0, 1]");
  if (!(seen_through_margin >= 0) || !(seen_through_margin_m >= 0)) return fail("seen-through margins must be >= 0");
  if (!(support_tolerance >= 0 && support_tolerance < 1)) return fail("support_tolerance must be in [0, 1)");
  if (min_seen_through < 1) return fail("min_seen_through must be at least 1");
  if (!(min_seen_through_share > 0 && min_seen_through_share <= 1))
    return fail("min_seen_through_share must be in (0, 1]");
  if (!(min_depth_m > 0 && max_depth_m > min_depth_m)) return fail("need 0 < min_depth_m < max_depth_m");
  if (min_region_px < 1) return fail("min_region_px must be at least 1");
  if (grow_px < -1 || grow_px > 64) return fail("grow_px must be in [-1, 64] (-1 = the cell size)");
  if (!(index_cell_m > 0)) return fail("index_cell_m must be > 0");
  if (max_cell_views < 1) return fail("max_cell_views must be at least 1");
  return true;
}

int TransientCellPx(const TransientTestOptions& options, int width) {
  return options.cell_px > 0 ? options.cell_px : std::max(2, static_cast<int>(std::lround(width / 160.0)));
}

TransientView MakeTransientView(const Camera& camera, const Rigid3d& cam_from_world, const cv::Mat& depth,
                                const TransientTestOptions& options) {
  if (depth.type() != CV_32FC1 || depth.cols != camera.width || depth.rows != camera.height)
    throw InputError(fmt::format("transient test: depth must be CV_32FC1 of the camera's size {}x{} (got {}x{})",
                                 camera.width, camera.height, depth.cols, depth.rows));
  TransientView view;
  view.camera = camera;
  view.cam_from_world = cam_from_world;
  view.cell_px = TransientCellPx(options, camera.width);
  const int c = view.cell_px;
  const int cells_x = CellsAlong(camera.width, c), cells_y = CellsAlong(camera.height, c);
  view.near = cv::Mat::zeros(cells_y, cells_x, CV_32FC1);
  view.far = cv::Mat::zeros(cells_y, cells_x, CV_32FC1);
  view.centre = cv::Mat::zeros(cells_y, cells_x, CV_32FC1);
  auto valid = [&](float d) { return d >= options.min_depth_m && d <= options.max_depth_m; };
  // A reading beyond max_depth_m is no sample to test, but it still says that the
  // witness saw free space up to there: a person seen against a far hall (a third of
  // some synthetic frames read > 10 m) is seen through by the views after they left.
  // It counts as a reading at max_depth_m. (Sensors that read 0 out of range say nothing.)
  const float beyond = static_cast<float>(options.max_depth_m);
  for (int cy = 0; cy < cells_y; ++cy)
    for (int cx = 0; cx < cells_x; ++cx) {
      float near = 0.f, far = 0.f;
      for (int v = cy * c; v < std::min((cy + 1) * c, camera.height); ++v) {
        const float* row = depth.ptr<float>(v);
        for (int u = cx * c; u < std::min((cx + 1) * c, camera.width); ++u) {
          float d = row[u];
          if (d > options.max_depth_m && std::isfinite(d)) d = beyond;
          if (!valid(d)) continue;
          near = near == 0.f ? d : std::min(near, d);
          far = std::max(far, d);
        }
      }
      view.near.at<float>(cy, cx) = near;
      view.far.at<float>(cy, cx) = far;
      const float d = depth.at<float>(std::min(cy * c + c / 2, camera.height - 1),
                                      std::min(cx * c + c / 2, camera.width - 1));
      view.centre.at<float>(cy, cx) = valid(d) ? d : 0.f;
    }
  return view;
}

bool IsTransient(const TransientPointVotes& votes, const TransientTestOptions& options) {
  const int said = votes.seen_through + votes.support;
  return votes.seen_through >= options.min_seen_through &&
         votes.seen_through >= options.min_seen_through_share * said;
}

TransientPixelsResult FindTransientPixels(const std::vector<TransientView>& views,
                                          const TransientTestOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("transient test options: " + why);
  const auto start = std::chrono::steady_clock::now();
  TransientPixelsResult result;
  const int n = static_cast<int>(views.size());
  result.cell_masks.resize(n);
  result.witnesses.resize(n);
  std::vector<int64_t> tested(n, 0), transient(n, 0);
  std::vector<double> voting_depths(n);
  std::vector<Eigen::AlignedBox3d> sample_boxes(n);
  tbb::parallel_for(0, n, [&](int i) {
    voting_depths[i] = internal::VotingDepth(views[i], options);
    for (const Eigen::Vector3d& x : internal::OverlapSamples(views[i])) sample_boxes[i].extend(x);
  });
  Eigen::AlignedBox3d bounds;
  for (const Eigen::AlignedBox3d& box : sample_boxes) bounds.extend(box);
  const internal::ViewGrid grid = internal::MakeVotingGrid(views, bounds, options);
  tbb::parallel_for(0, n, [&](int i) {
    const TransientView& view = views[i];
    result.witnesses[i] = internal::ChooseWitnesses(views, i, options, voting_depths, &grid);
    const Rigid3d world_from_cam = view.cam_from_world.Inverse();
    cv::Mat mask = cv::Mat::zeros(view.centre.size(), CV_8UC1);
    for (int cy = 0; cy < view.centre.rows; ++cy)
      for (int cx = 0; cx < view.centre.cols; ++cx) {
        const float d = view.centre.at<float>(cy, cx);
        if (d <= 0.f) continue;
        ++tested[i];
        const Eigen::Vector3d x = CellPointInWorld(view, world_from_cam, cx, cy, d);
        TransientPointVotes votes;
        for (int j : result.witnesses[i]) Vote(views[j], x, options, &votes);
        if (IsTransient(votes, options)) mask.at<uint8_t>(cy, cx) = 255;
      }
    // Isolated transient cells are depth noise or a silhouette pixel, not a mover.
    cv::Mat labels, stats, centroids;
    const int num = cv::connectedComponentsWithStats(mask, labels, stats, centroids, 8, CV_32S);
    const int min_cells = (options.min_region_px + view.cell_px * view.cell_px - 1) / (view.cell_px * view.cell_px);
    for (int cy = 0; cy < mask.rows; ++cy)
      for (int cx = 0; cx < mask.cols; ++cx) {
        const int label = labels.at<int>(cy, cx);
        if (label > 0 && label < num && stats.at<int>(label, cv::CC_STAT_AREA) < min_cells)
          mask.at<uint8_t>(cy, cx) = 0;
      }
    ExtendThroughUnreadBorders(view.near, &mask);
    transient[i] = cv::countNonZero(mask);
    result.cell_masks[i] = mask;
  });
  for (int i = 0; i < n; ++i) {
    result.tested_cells += tested[i];
    result.transient_cells += transient[i];
  }
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

cv::Mat FullResolutionMask(const cv::Mat& cell_mask, int width, int height, const TransientTestOptions& options) {
  if (cell_mask.empty()) return cv::Mat::zeros(height, width, CV_8UC1);
  const int c = TransientCellPx(options, width);
  cv::Mat up;
  cv::resize(cell_mask, up, cv::Size(cell_mask.cols * c, cell_mask.rows * c), 0, 0, cv::INTER_NEAREST);
  cv::Mat mask = up(cv::Rect(0, 0, std::min(width, up.cols), std::min(height, up.rows))).clone();
  if (mask.cols != width || mask.rows != height) {
    cv::Mat padded = cv::Mat::zeros(height, width, CV_8UC1);
    mask.copyTo(padded(cv::Rect(0, 0, mask.cols, mask.rows)));
    mask = padded;
  }
  const int grow = options.grow_px >= 0 ? options.grow_px : c;
  if (grow > 0) {
    const int k = 2 * grow + 1;
    cv::dilate(mask, mask, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(k, k)));
  }
  return mask;
}

std::vector<TransientPointVotes> VoteOnPoints(const std::vector<TransientView>& views,
                                              const std::vector<Eigen::Vector3f>& points_in_world,
                                              const TransientTestOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("transient test options: " + why);
  std::vector<TransientPointVotes> votes(points_in_world.size());
  Eigen::AlignedBox3d bounds;
  for (const Eigen::Vector3f& p : points_in_world) bounds.extend(p.cast<double>());
  const internal::ViewGrid grid = internal::MakeVotingGrid(views, bounds, options);
  tbb::parallel_for(tbb::blocked_range<size_t>(0, points_in_world.size(), 256),
                    [&](const tbb::blocked_range<size_t>& r) {
                      for (size_t k = r.begin(); k < r.end(); ++k) {
                        const Eigen::Vector3d x = points_in_world[k].cast<double>();
                        for (int j : grid.Views(grid.CellOf(x))) Vote(views[j], x, options, &votes[k]);
                      }
                    });
  return votes;
}

std::string TransientPixelsResult::Summary() const {
  const double share = tested_cells > 0 ? 100.0 * transient_cells / tested_cells : 0.0;
  return fmt::format("transient test: {} of {} cells transient ({:.1f} %) in {} views, {:.1f} s", transient_cells,
                     tested_cells, share, cell_masks.size(), seconds);
}

}  // namespace dnd
