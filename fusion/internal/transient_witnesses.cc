#include "fusion/internal/transient_witnesses.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include <fmt/format.h>
#include <opencv2/core.hpp>

#include "core/error.h"

namespace dnd::internal {

namespace {

// ProjectToCell's cheap pinhole bound: distortion moves pixels by less than a quarter image.
constexpr double kPinholeMargin = 0.25;

}  // namespace

Eigen::Vector3d CellPointInWorld(const TransientView& view, const Rigid3d& world_from_cam, int cx, int cy,
                                 float depth) {
  const int u = std::min(cx * view.cell_px + view.cell_px / 2, view.camera.width - 1);
  const int v = std::min(cy * view.cell_px + view.cell_px / 2, view.camera.height - 1);
  const Eigen::Vector3d ray = view.camera.CamFromImg(Eigen::Vector2d(u, v));
  return world_from_cam * (ray * static_cast<double>(depth));
}

bool ProjectToCell(const TransientView& view, const Eigen::Vector3d& point_in_world, int* cx, int* cy, double* z) {
  const Eigen::Vector3d point_in_cam = view.cam_from_world * point_in_world;
  *z = point_in_cam.z();
  if (!(point_in_cam.z() > 1e-3)) return false;
  // A cheap pinhole bound first: the full camera model is the expensive part.
  const double fx = view.camera.FocalX(), fy = view.camera.FocalY();
  const double xn = point_in_cam.x() / point_in_cam.z(), yn = point_in_cam.y() / point_in_cam.z();
  const double w = view.camera.width, h = view.camera.height;
  const double u0 = fx * xn + view.camera.PrincipalX(), v0 = fy * yn + view.camera.PrincipalY();
  if (u0 < -kPinholeMargin * w || u0 > (1 + kPinholeMargin) * w || v0 < -kPinholeMargin * h ||
      v0 > (1 + kPinholeMargin) * h)
    return false;
  const Eigen::Vector2d pixel = view.camera.ImgFromCam(point_in_cam);
  if (!std::isfinite(pixel.x()) || !std::isfinite(pixel.y())) return false;
  if (pixel.x() < -0.5 || pixel.y() < -0.5 || pixel.x() >= w - 0.5 || pixel.y() >= h - 0.5) return false;
  *cx = std::min(static_cast<int>((pixel.x() + 0.5) / view.cell_px), view.near.cols - 1);
  *cy = std::min(static_cast<int>((pixel.y() + 0.5) / view.cell_px), view.near.rows - 1);
  return true;
}

double VotingDepth(const TransientView& view, const TransientTestOptions& options) {
  double farthest = 0.0;
  if (!view.far.empty()) cv::minMaxLoc(view.far, nullptr, &farthest);
  return farthest * (1.0 + options.support_tolerance);
}

ViewGrid MakeVotingGrid(const std::vector<TransientView>& views, const Eigen::AlignedBox3d& bounds,
                        const TransientTestOptions& options) {
  std::vector<ViewVolume> volumes(views.size());
  for (size_t v = 0; v < views.size(); ++v) {
    const Camera& camera = views[v].camera;
    if (!(camera.FocalX() > 0 && camera.FocalY() > 0))
      throw InputError(fmt::format("transient test: view {} has focal lengths {} / {} (need > 0)", v,
                                   camera.FocalX(), camera.FocalY()));
    ViewVolume& volume = volumes[v];
    volume.cam_from_world = views[v].cam_from_world;
    volume.fx = camera.FocalX();
    volume.fy = camera.FocalY();
    volume.cx = camera.PrincipalX();
    volume.cy = camera.PrincipalY();
    volume.width = camera.width;
    volume.height = camera.height;
    volume.margin = kPinholeMargin;
    // A hair deeper than VotingDepth: the planes are transformed in floating point.
    volume.max_depth_m = VotingDepth(views[v], options) * (1 + 1e-9) + 1e-6;
  }
  return ViewGrid(volumes, bounds, options.index_cell_m, options.max_cell_views);
}

std::vector<Eigen::Vector3d> OverlapSamples(const TransientView& view) {
  const Rigid3d world_from_cam = view.cam_from_world.Inverse();
  std::vector<Eigen::Vector3d> samples;
  const int step = 8;
  for (int cy = step / 2; cy < view.centre.rows; cy += step)
    for (int cx = step / 2; cx < view.centre.cols; cx += step) {
      const float d = view.centre.at<float>(cy, cx);
      if (d > 0.f) samples.push_back(CellPointInWorld(view, world_from_cam, cx, cy, d));
    }
  return samples;
}

std::vector<int> ChooseWitnesses(const std::vector<TransientView>& views, int i, const TransientTestOptions& options,
                                 const std::vector<double>& voting_depths, const ViewGrid* grid) {
  const std::vector<Eigen::Vector3d> samples = OverlapSamples(views[i]);
  std::vector<int> candidates;
  if (samples.empty()) return candidates;
  const double need = options.min_overlap * samples.size();
  // Whether view j sees enough of the samples; stops once the answer is known.
  auto overlaps = [&](int j) {
    int inside = 0;
    for (size_t k = 0; k < samples.size(); ++k) {
      if (inside >= need) return true;
      if (inside + static_cast<double>(samples.size() - k) < need) return false;
      int cx, cy;
      double z;
      inside += ProjectToCell(views[j], samples[k], &cx, &cy, &z) && z <= voting_depths[j];
    }
    return inside >= need;
  };
  const int n = static_cast<int>(views.size());
  if (!grid) {
    for (int j = 0; j < n; ++j)
      if (j != i && overlaps(j)) candidates.push_back(j);
  } else {
    // How many samples lie in a cube that lists each view: at least how many it sees.
    std::vector<int> cells;
    int stride = 1;
    for (const Eigen::Vector3d& x : samples) {
      const int cell = grid->CellOf(x);
      cells.push_back(cell);
      stride = std::max(stride, grid->Stride(cell));
    }
    std::sort(cells.begin(), cells.end());
    std::vector<std::pair<int, int>> listed;  // (view, samples in its cubes)
    for (size_t a = 0; a < cells.size();) {
      size_t b = a;
      while (b < cells.size() && cells[b] == cells[a]) ++b;
      for (int j : grid->Views(cells[a]))
        if (j != i && j % stride == 0) listed.emplace_back(j, static_cast<int>(b - a));
      a = b;
    }
    std::sort(listed.begin(), listed.end());
    for (size_t a = 0; a < listed.size();) {
      size_t b = a;
      int count = 0;
      for (; b < listed.size() && listed[b].first == listed[a].first; ++b) count += listed[b].second;
      if (count >= need && overlaps(listed[a].first)) candidates.push_back(listed[a].first);
      a = b;
    }
  }
  const int m = static_cast<int>(candidates.size());
  if (m <= options.max_witnesses) return candidates;
  std::vector<int> chosen;
  const int k = options.max_witnesses;
  for (int t = 0; t < k; ++t) chosen.push_back(candidates[static_cast<int>(std::lround(t * (m - 1.0) / (k - 1.0)))]);
  chosen.erase(std::unique(chosen.begin(), chosen.end()), chosen.end());
  return chosen;
}

}  // namespace dnd::internal
