#include "mapping/partition_recording.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <fmt/format.h>

#include "core/error.h"

namespace dnd {
namespace {

struct Cell {
  Eigen::AlignedBox3d box;
  std::vector<int> images;
};

// Cuts `cell` into `k` cells of (almost) equal image counts, appended to `out` in
// a fixed order (lower side first), so that partition indices are deterministic.
void Bisect(const std::vector<Eigen::Vector3d>& centres, Cell cell, int k, std::vector<Cell>* out) {
  if (k == 1) {
    out->push_back(std::move(cell));
    return;
  }
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (int i : cell.images) {
    lo = lo.cwiseMin(centres[i]);
    hi = hi.cwiseMax(centres[i]);
  }
  int axis = 0;
  (hi - lo).maxCoeff(&axis);
  std::vector<int> sorted = cell.images;
  std::stable_sort(sorted.begin(), sorted.end(), [&](int a, int b) { return centres[a][axis] < centres[b][axis]; });
  const int k_low = k / 2;
  const int n = static_cast<int>(sorted.size());
  const int n_low = static_cast<int>(std::lround(static_cast<double>(n) * k_low / k));
  // Halfway between the last image of the lower side and the first of the upper.
  const double cut = 0.5 * (centres[sorted[n_low - 1]][axis] + centres[sorted[n_low]][axis]);
  Cell low, high;
  low.box = high.box = cell.box;
  low.box.max()[axis] = cut;
  high.box.min()[axis] = cut;
  low.images.assign(sorted.begin(), sorted.begin() + n_low);
  high.images.assign(sorted.begin() + n_low, sorted.end());
  std::sort(low.images.begin(), low.images.end());
  std::sort(high.images.begin(), high.images.end());
  Bisect(centres, std::move(low), k_low, out);
  Bisect(centres, std::move(high), k - k_low, out);
}

}  // namespace

bool PartitionOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (partitions < 0) return fail(fmt::format("partitions must be >= 0 (got {})", partitions));
  if (images_per_partition < 0)
    return fail(fmt::format("images per partition must be >= 0 (got {})", images_per_partition));
  if (partitions == 0 && images_per_partition == 0)
    return fail("give the number of partitions or a target number of images per partition");
  if (!(overlap_m >= 0.0) || !std::isfinite(overlap_m))
    return fail(fmt::format("partition overlap must be finite and >= 0 m (got {})", overlap_m));
  if (min_images < 1) return fail(fmt::format("min_images must be >= 1 (got {})", min_images));
  return true;
}

std::vector<RecordingPartition> PartitionRecording(const std::vector<Eigen::Vector3d>& camera_centres,
                                                   const PartitionOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("partitions: " + why);
  const int n = static_cast<int>(camera_centres.size());
  for (int i = 0; i < n; ++i)
    if (!camera_centres[i].allFinite()) throw InputError(fmt::format("partitions: camera centre {} is not finite", i));
  const int k = options.partitions > 0 ? options.partitions
                                       : (n + options.images_per_partition - 1) / options.images_per_partition;
  if (k > n)
    throw InputError(fmt::format("partitions: {} partitions for {} images (at most one partition per image)", k, n));

  Cell all;
  const double inf = std::numeric_limits<double>::infinity();
  all.box = Eigen::AlignedBox3d(Eigen::Vector3d::Constant(-inf), Eigen::Vector3d::Constant(inf));
  all.images.resize(n);
  for (int i = 0; i < n; ++i) all.images[i] = i;
  std::vector<Cell> cells;
  Bisect(camera_centres, std::move(all), std::max(k, 1), &cells);

  std::vector<RecordingPartition> partitions;
  for (size_t p = 0; p < cells.size(); ++p) {
    RecordingPartition part;
    part.index = static_cast<int>(p);
    part.core_cell = cells[p].box;
    part.core = cells[p].images;
    for (int i = 0; i < n; ++i)
      // exteriorDistance is 0 inside and finite outside, also for unbounded sides.
      if (cells[p].box.exteriorDistance(camera_centres[i]) <= options.overlap_m) part.images.push_back(i);
    if (static_cast<int>(part.images.size()) < options.min_images)
      throw InputError(fmt::format(
          "partitions: partition {} of {} would hold {} images (need at least {}); use fewer partitions or a "
          "larger overlap",
          p, cells.size(), part.images.size(), options.min_images));
    partitions.push_back(std::move(part));
  }
  return partitions;
}

}  // namespace dnd
