#include <algorithm>
#include <cmath>
#include <unordered_map>

#include <tbb/parallel_for.h>

#include "mapping/mvs/internal.h"

namespace dnd::mvs_internal {

namespace {

// Triangulation-angle weight: too small an angle gives poorly conditioned depth,
// so pairs below the minimum score 0 and the weight saturates at 4x the minimum
// (COLMAP's view selection uses the same idea); very wide angles foreshorten the
// window beyond what NCC tolerates, so the weight falls again from 30 to 60 degrees.
double AngleWeight(double angle_rad, double min_angle_rad) {
  if (angle_rad < min_angle_rad) return 0.0;
  constexpr double kWide = 30.0 * M_PI / 180.0, kTooWide = 60.0 * M_PI / 180.0;
  if (angle_rad > kWide) return std::max(0.0, (kTooWide - angle_rad) / (kTooWide - kWide));
  return std::min(1.0, angle_rad / (4.0 * min_angle_rad));
}

// One view's sighting of a point: the angle weight of the pair (reference, view)
// at the point and the unit ray from the point to the view's centre.
struct Sighting {
  int view;
  double weight;
  Eigen::Vector3d ray;
};

Sighting SightingOf(int view, const Eigen::Vector3d& point, const Eigen::Vector3d& ref_center,
                    const Eigen::Vector3d& view_center, double min_angle_rad) {
  const Eigen::Vector3d ray = (view_center - point).normalized();
  const double triangulation_angle = std::acos(std::clamp((ref_center - point).normalized().dot(ray), -1.0, 1.0));
  return {view, AngleWeight(triangulation_angle, min_angle_rad), ray};
}

// How much a candidate adds at a point that chosen neighbours already see: the
// product, over those neighbours, of its angle to each at the point over
// `diversity_rad` (capped at 1). Neighbours that all lie along one baseline from the
// reference (frames of one revisit, a few centimetres apart) repeat the same
// aliasing of a periodic texture, so their costs agree on the wrong depth, and the
// geometric and fusion checks then agree too (Goesele et al., "Multi-View Stereo for
// Community Photo Collections", ICCV 2007, weight the chosen views' separation the
// same way). 0 turns the term off.
double Diversity(const Eigen::Vector3d& ray, const std::vector<Eigen::Vector3d>& chosen_rays, double diversity_rad) {
  if (diversity_rad <= 0) return 1.0;
  const double cos_diversity = std::cos(diversity_rad);
  double factor = 1.0;
  for (const Eigen::Vector3d& other : chosen_rays) {
    const double c = ray.dot(other);
    if (c > cos_diversity) factor *= std::acos(std::min(c, 1.0)) / diversity_rad;
  }
  return factor;
}

// Greedy multi-cover over the reference's sparse points: each point wants to be
// seen by `target` neighbours (the views its cost is averaged over), and the next
// neighbour is the view that adds the most angle-weighted (and diversity-weighted)
// sightings of points not yet covered. Ranking views by their total shared points
// instead picks several views of the same image part and leaves the rest of the
// image with fewer than `target` neighbours (no depth there); on the synthetic
// venue this raised the share of pixels seen by >= 3 chosen neighbours from 0.60 to
// about 0.74.
std::vector<int> GreedyCover(const std::vector<std::vector<Sighting>>& seen_by, int num_views, int target,
                             int max_neighbors, double diversity_rad) {
  std::vector<int> cover(seen_by.size(), 0);
  std::vector<std::vector<Eigen::Vector3d>> chosen_rays(seen_by.size());
  std::vector<char> taken(num_views, 0);
  std::vector<int> chosen;
  double first_gain = 0.0;
  while (static_cast<int>(chosen.size()) < max_neighbors) {
    std::vector<double> gain(num_views, 0.0);
    for (size_t p = 0; p < seen_by.size(); ++p) {
      // Points covered already still count a little: spare views stand in for a
      // neighbour that turns out occluded at a pixel.
      const double need = cover[p] < target ? 1.0 : 0.1;
      for (const Sighting& s : seen_by[p])
        if (!taken[s.view]) gain[s.view] += need * s.weight * Diversity(s.ray, chosen_rays[p], diversity_rad);
    }
    int best = -1;
    for (int j = 0; j < num_views; ++j)
      if (!taken[j] && gain[j] > 0 && (best < 0 || gain[j] > gain[best])) best = j;
    // Candidates far weaker than the first add noise, not evidence.
    if (best < 0 || (first_gain > 0 && gain[best] < 0.05 * first_gain)) break;
    if (first_gain == 0) first_gain = gain[best];
    taken[best] = 1;
    chosen.push_back(best);
    for (size_t p = 0; p < seen_by.size(); ++p)
      for (const Sighting& s : seen_by[p])
        if (s.view == best && s.weight > 0) {
          ++cover[p];
          chosen_rays[p].push_back(s.ray);
        }
  }
  return chosen;
}

struct VoxelKey {
  int64_t x, y, z;
  bool operator==(const VoxelKey& o) const { return x == o.x && y == o.y && z == o.z; }
};
struct VoxelHash {
  size_t operator()(const VoxelKey& k) const {
    return static_cast<size_t>(k.x * 73856093LL ^ k.y * 19349663LL ^ k.z * 83492791LL);
  }
};

}  // namespace

std::vector<std::vector<int>> SelectNeighbors(const std::vector<MvsView>& views,
                                              const std::vector<WorkingView>& working, const MvsOptions& options) {
  const int n = static_cast<int>(views.size());
  const double min_angle = options.min_triangulation_angle_deg * M_PI / 180.0;
  std::vector<std::vector<int>> neighbors(n);
  const int target = std::max(1, options.num_best_views);
  const double diversity = options.neighbor_diversity_deg * M_PI / 180.0;

  // Who saw each sparse point: by id (a track), and by position, because maps
  // lifted from sensor depth have short tracks (the same surface spot seen by two
  // views is often two points): a view sees a point when it has a point of its own
  // within a depth-relative radius of it.
  constexpr double kVoxel = 0.1;  // metres, >= the largest search radius below
  auto key_of = [](const Eigen::Vector3d& p) {
    return VoxelKey{static_cast<int64_t>(std::floor(p.x() / kVoxel)), static_cast<int64_t>(std::floor(p.y() / kVoxel)),
                    static_cast<int64_t>(std::floor(p.z() / kVoxel))};
  };
  std::unordered_map<int64_t, std::vector<int>> views_of_id;
  std::unordered_map<VoxelKey, std::vector<std::pair<int, Eigen::Vector3d>>, VoxelHash> grid;
  bool have_points = false;
  for (int i = 0; i < n; ++i)
    for (size_t k = 0; k < views[i].points_in_world.size(); ++k) {
      const Eigen::Vector3d& p = views[i].points_in_world[k];
      if (k < views[i].point_ids.size() && views[i].point_ids[k] >= 0) views_of_id[views[i].point_ids[k]].push_back(i);
      grid[key_of(p)].emplace_back(i, p);
      have_points = true;
    }

  tbb::parallel_for(0, n, [&](int i) {
    const WorkingView& ref = working[i];
    if (have_points && !views[i].points_in_world.empty()) {
      std::vector<std::vector<Sighting>> seen_by;
      std::vector<char> sees(n);
      for (size_t k = 0; k < views[i].points_in_world.size(); ++k) {
        const Eigen::Vector3d& p = views[i].points_in_world[k];
        const double depth = (ref.cam_from_world * p).z();
        if (!(depth > 0)) continue;
        std::fill(sees.begin(), sees.end(), 0);
        if (k < views[i].point_ids.size() && views[i].point_ids[k] >= 0)
          for (int j : views_of_id[views[i].point_ids[k]]) sees[j] = 1;
        const double radius = std::clamp(0.015 * depth, 0.02, kVoxel);
        const VoxelKey c = key_of(p);
        for (int64_t dx = -1; dx <= 1; ++dx)
          for (int64_t dy = -1; dy <= 1; ++dy)
            for (int64_t dz = -1; dz <= 1; ++dz) {
              const auto it = grid.find(VoxelKey{c.x + dx, c.y + dy, c.z + dz});
              if (it == grid.end()) continue;
              for (const auto& [j, q] : it->second)
                if ((q - p).squaredNorm() <= radius * radius) sees[j] = 1;
            }
        std::vector<Sighting> row;
        for (int j = 0; j < n; ++j) {
          if (j == i || !sees[j]) continue;
          const Sighting s = SightingOf(j, p, ref.center_in_world, working[j].center_in_world, min_angle);
          if (s.weight > 0) row.push_back(s);
        }
        if (!row.empty()) seen_by.push_back(std::move(row));
      }
      neighbors[i] = GreedyCover(seen_by, n, target, options.num_neighbors, diversity);
      return;
    }
    // No sparse points: frustum overlap. A grid of the reference's rays at five
    // depths spread evenly in log depth over its range (even in inverse depth, a
    // wide fallback range such as 0.2-20 m would put four of five within 2 m),
    // projected into each candidate; every sample that lands inside is a "point"
    // the candidate sees, weighted by its triangulation angle, and the same greedy
    // cover chooses.
    const Rigid3d world_from_ref = ref.cam_from_world.Inverse();
    std::vector<Eigen::Vector3d> samples;
    for (int level = 0; level < 5; ++level) {
      const double inv =
          1.0 / (ref.min_depth * std::pow(ref.max_depth / ref.min_depth, (level + 0.5) / 5.0));
      for (int gy = 0; gy < 6; ++gy)
        for (int gx = 0; gx < 8; ++gx) {
          const Eigen::Vector3d px((gx + 0.5) * ref.camera.width / 8.0, (gy + 0.5) * ref.camera.height / 6.0, 1.0);
          samples.push_back(world_from_ref * (ref.K_inv * px / inv));
        }
    }
    std::vector<std::vector<Sighting>> seen_by(samples.size());
    for (int j = 0; j < n; ++j) {
      if (j == i) continue;
      const WorkingView& src = working[j];
      for (size_t k = 0; k < samples.size(); ++k) {
        const Eigen::Vector3d pc = src.cam_from_world * samples[k];
        if (pc.z() <= 1e-6) continue;
        const Eigen::Vector3d q = src.K * pc;
        const double u = q.x() / q.z(), v = q.y() / q.z();
        if (u < 0 || v < 0 || u > src.camera.width - 1 || v > src.camera.height - 1) continue;
        const Sighting s = SightingOf(j, samples[k], ref.center_in_world, src.center_in_world, min_angle);
        if (s.weight > 0) seen_by[k].push_back(s);
      }
    }
    neighbors[i] = GreedyCover(seen_by, n, target, options.num_neighbors, diversity);
  });
  return neighbors;
}

}  // namespace dnd::mvs_internal
