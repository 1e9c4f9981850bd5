#include "depth/internal/project_candidates.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include <opencv2/core.hpp>

namespace dnd::internal {
namespace {

// A sparse point on a flat patch as an occluder: a disc in its tangent plane
// (camera frame).
struct Disc {
  Eigen::Vector3d center, normal;
  double radius;
};

// Whether the segment from the camera centre to `point` (camera frame) crosses
// `disc` at a depth below depth(point) / (1 + ratio).
bool DiscHides(const Disc& disc, const Eigen::Vector3d& point, double ratio) {
  const double along = disc.normal.dot(point);
  if (std::abs(along) < 1e-12) return false;
  const double s = disc.normal.dot(disc.center) / along;  // crossing = s * point
  if (!(s > 0 && s * (1 + ratio) < 1)) return false;
  return (s * point - disc.center).squaredNorm() <= disc.radius * disc.radius;
}

// Projects a point: false when it is outside the depth range or the field of view,
// folded by the distortion, or off the image by more than the splat radius.
bool Project(const QueryView& view, const Eigen::Vector3d& point_in_world, Projected* out) {
  const ReprojectOptions& options = *view.options;
  const Eigen::Vector3d point_in_cam = view.R * point_in_world + view.t;
  const double z = point_in_cam.z();
  if (!(z >= options.min_depth && z <= options.max_depth)) return false;
  const double x = point_in_cam.x() / z, y = point_in_cam.y() / z;
  if (x < view.fov.x_min || x > view.fov.x_max || y < view.fov.y_min || y > view.fov.y_max) return false;
  const Eigen::Vector2d pixel = (*view.pixel)(point_in_cam);
  if (view.distorted && !view.fold_free->Contains(x, y)) {
    // Inside the field of view the distortion may still fold (its polynomial turns
    // back); a folded point does not unproject to its own ray.
    const Eigen::Vector3d ray = view.camera->CamFromImg(pixel);
    if (!ray.allFinite() || std::abs(ray.x() - x) + std::abs(ray.y() - y) > 1e-3) return false;
  }
  constexpr double kFar = 1e9;  // pixels; also rejects NaN
  if (!(std::abs(pixel.x()) < kFar && std::abs(pixel.y()) < kFar)) return false;
  const int u = RoundToPixel(pixel.x());
  const int v = RoundToPixel(pixel.y());
  const int r = options.splat_radius;
  if (u < -r || v < -r || u >= view.camera->width + r || v >= view.camera->height + r) return false;
  out->u = u;
  out->v = v;
  out->depth = static_cast<float>(z);
  return true;
}

// Whether any point inside the block's bounds can pass Project's depth and
// field-of-view tests; those are linear inequalities in the camera frame (x <=
// x_max z, ...), so a box whose 8 corners all fail one of them holds no such point.
// `screen_area`: the area of the pixel rectangle the box projects into (pinhole
// approximation, px^2), or infinity when part of it is nearer than min_depth.
bool BlockInView(const QueryView& view, const DenseBlock& block, double* screen_area) {
  const ReprojectOptions& options = *view.options;
  double z_min = std::numeric_limits<double>::infinity(), z_max = -z_min;
  double x_min = z_min, x_max = -z_min, y_min = z_min, y_max = -z_min;  // x/z, y/z
  // Per plane, whether every corner so far lies outside it.
  bool left = true, right = true, top = true, bottom = true;
  for (int c = 0; c < 8; ++c) {
    const Eigen::Vector3d corner((c & 1 ? block.max_corner : block.min_corner).x(),
                                 (c & 2 ? block.max_corner : block.min_corner).y(),
                                 (c & 4 ? block.max_corner : block.min_corner).z());
    const Eigen::Vector3d p = view.R * corner + view.t;
    z_min = std::min(z_min, p.z());
    z_max = std::max(z_max, p.z());
    left = left && p.x() < view.fov.x_min * p.z();
    right = right && p.x() > view.fov.x_max * p.z();
    top = top && p.y() < view.fov.y_min * p.z();
    bottom = bottom && p.y() > view.fov.y_max * p.z();
    x_min = std::min(x_min, p.x() / p.z()), x_max = std::max(x_max, p.x() / p.z());
    y_min = std::min(y_min, p.y() / p.z()), y_max = std::max(y_max, p.y() / p.z());
  }
  if (z_max < options.min_depth || z_min > options.max_depth) return false;
  if (left || right || top || bottom) return false;
  *screen_area = z_min < options.min_depth
                     ? std::numeric_limits<double>::infinity()
                     : (view.focal * (x_max - x_min) + 1) * (view.camera->FocalY() * (y_max - y_min) + 1);
  return true;
}

// The end of the block's points to draw: its coarsest level with at least
// lod_points_per_px points per pixel of `screen_area`, else all of them.
uint32_t LevelOfDetailEnd(const DenseBlockIndex& index, const DenseBlock& block, const QueryView& view,
                          double screen_area) {
  const double density = view.options->lod_points_per_px;
  if (!(density > 0) || !std::isfinite(screen_area)) return block.end;
  for (int l = 0; l < index.options().levels; ++l)
    if (block.level_end[l] - block.begin >= density * screen_area) return block.level_end[l];
  return block.end;
}

}  // namespace

Candidates ProjectCandidates(const MapBundle& map, const DenseBlockIndex* blocks, const QueryView& view,
                             const MapVisibility* visibility, ReprojectStats* stats) {
  const ReprojectOptions& options = *view.options;
  const int num_sparse = static_cast<int>(map.points.size());
  std::vector<uint32_t> range_begin, range_end;  // in block order, the dense points to draw
  if (blocks != nullptr) {
    stats->blocks = static_cast<int>(blocks->blocks().size());
    stats->dense_points = blocks->num_points();
    for (const DenseBlock& block : blocks->blocks()) {
      double screen_area = std::numeric_limits<double>::infinity();
      if (options.cull_blocks && !BlockInView(view, block, &screen_area)) continue;
      range_begin.push_back(block.begin);
      range_end.push_back(LevelOfDetailEnd(*blocks, block, view, screen_area));
    }
  }
  const int num_ranges = static_cast<int>(range_begin.size());
  std::vector<int64_t> slot(num_ranges + 1, num_sparse);  // first candidate of each range
  for (int b = 0; b < num_ranges; ++b) slot[b + 1] = slot[b] + (range_end[b] - range_begin[b]);
  stats->blocks_in_view = num_ranges;
  stats->dense_drawn = slot[num_ranges] - num_sparse;

  Candidates out;
  out.projected.resize(slot[num_ranges]);
  out.keep.assign(out.projected.size(), kOut);
  auto test = [&](int64_t c, int index, const Eigen::Vector3f& position) {
    const Eigen::Vector3d point_in_world = position.cast<double>();
    Projected& p = out.projected[c];
    if (!Project(view, point_in_world, &p)) return;
    if (visibility != nullptr && visibility->seen_through(index)) return;
    p.index = index;
    const bool visible = visibility == nullptr || visibility->Visible(index, point_in_world, view.center, options);
    out.keep[c] = visible ? kDrawn : kHidden;
  };
  cv::parallel_for_(cv::Range(0, num_sparse), [&](const cv::Range& range) {
    for (int i = range.start; i < range.end; ++i) test(i, i, map.points[i].point_in_world);
  });
  cv::parallel_for_(cv::Range(0, num_ranges), [&](const cv::Range& range) {
    for (int b = range.start; b < range.end; ++b)
      for (uint32_t k = range_begin[b]; k < range_end[b]; ++k)
        test(slot[b] + (k - range_begin[b]), num_sparse + static_cast<int>(blocks->dense_index(k)),
             blocks->position(k));
  });
  stats->points_in_view = out.projected.size() - std::count(out.keep.begin(), out.keep.end(), kOut);
  return out;
}

void HideBehindDiscs(const MapBundle& map, const QueryView& view, const MapVisibility& visibility, size_t modeled_end,
                     Candidates* candidates) {
  const ReprojectOptions& options = *view.options;
  const int width = view.camera->width, height = view.camera->height;
  const MapPoints points(map);
  const std::vector<Projected>& projected = candidates->projected;
  std::vector<uint8_t>& keep = candidates->keep;
  // Candidates past modeled_end are points MapVisibility does not model (no disc,
  // not tested against discs).
  const int num_candidates = static_cast<int>(std::min(modeled_end, projected.size()));
  constexpr int kTile = 16;
  const int tiles_x = (width + kTile - 1) / kTile, tiles_y = (height + kTile - 1) / kTile;
  // Each disc and the tiles it may reach, then the tiles' lists filled in order of
  // the discs' near depths (one sort of the discs instead of one per tile): nearest
  // first, so that a point stops at the first disc that cannot reach in front of it.
  struct Reach {
    int tx0, tx1, ty0, ty1;
  };
  std::vector<Disc> unsorted;
  std::vector<Reach> reaches;
  for (int c = 0; c < num_candidates; ++c) {
    if (keep[c] == kOut) continue;
    const Projected& p = projected[c];
    if (visibility.normal(p.index).squaredNorm() <= 0.5f) continue;  // not on a flat patch
    Disc disc;
    disc.center = view.R * points.position(p.index).cast<double>() + view.t;
    disc.normal = view.R * visibility.normal(p.index).cast<double>();
    disc.radius = std::max(options.occlusion_footprint, options.disc_spacing_factor * visibility.spacing(p.index));
    // The disc's near edge may be up to `radius` closer than its centre.
    const double near = std::max(options.min_depth, disc.center.z() - disc.radius);
    const int reach =
        static_cast<int>(std::min<double>(options.max_disc_px, std::ceil(view.focal * disc.radius / near)));
    const int tx0 = std::max(0, (p.u - reach) / kTile), tx1 = std::min(tiles_x - 1, (p.u + reach) / kTile);
    const int ty0 = std::max(0, (p.v - reach) / kTile), ty1 = std::min(tiles_y - 1, (p.v + reach) / kTile);
    if (p.u + reach < 0 || p.v + reach < 0) continue;
    unsorted.push_back(disc);
    reaches.push_back({tx0, tx1, ty0, ty1});
  }
  std::vector<int> order(unsorted.size());
  std::iota(order.begin(), order.end(), 0);
  std::vector<double> unsorted_near(unsorted.size());
  for (size_t d = 0; d < unsorted.size(); ++d) unsorted_near[d] = unsorted[d].center.z() - unsorted[d].radius;
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return unsorted_near[a] < unsorted_near[b]; });
  std::vector<Disc> discs(unsorted.size());
  std::vector<double> near_depth(unsorted.size());
  std::vector<std::vector<int>> tile_discs(static_cast<size_t>(tiles_x) * tiles_y);
  for (size_t id = 0; id < order.size(); ++id) {
    discs[id] = unsorted[order[id]];
    near_depth[id] = unsorted_near[order[id]];
    const Reach& r = reaches[order[id]];
    for (int ty = r.ty0; ty <= r.ty1; ++ty)
      for (int tx = r.tx0; tx <= r.tx1; ++tx) tile_discs[ty * tiles_x + tx].push_back(static_cast<int>(id));
  }
  std::vector<uint8_t> hidden(num_candidates, 0);
  cv::parallel_for_(cv::Range(0, num_candidates), [&](const cv::Range& range) {
    for (int c = range.start; c < range.end; ++c) {
      // Dense points without observing images keep to the z-buffer tests, as
      // before they could have observers: tested against the sparse points'
      // discs too, a --dense map's prior lost coverage (tiny seed 7: 0.62 -> 0.58).
      const Projected& p = projected[c];
      if (keep[c] != kDrawn || !points.modeled(p.index)) continue;
      const int tx = std::clamp(p.u, 0, width - 1) / kTile, ty = std::clamp(p.v, 0, height - 1) / kTile;
      const Eigen::Vector3d point = view.R * points.position(p.index).cast<double>() + view.t;
      const double reach_depth = point.z() / (1 + options.see_through_ratio);
      for (int id : tile_discs[ty * tiles_x + tx]) {
        if (near_depth[id] >= reach_depth) break;
        if (DiscHides(discs[id], point, options.see_through_ratio)) {
          hidden[c] = 1;
          break;
        }
      }
    }
  });
  for (int c = 0; c < num_candidates; ++c)
    if (hidden[c]) keep[c] = kHidden;
}

}  // namespace dnd::internal
