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

double TriangulationAngle(const Eigen::Vector3d& point, const Eigen::Vector3d& c1, const Eigen::Vector3d& c2) {
  const Eigen::Vector3d a = (c1 - point).normalized(), b = (c2 - point).normalized();
  return std::acos(std::clamp(a.dot(b), -1.0, 1.0));
}

}  // namespace

std::vector<std::vector<int>> SelectNeighbors(const std::vector<MvsView>& views,
                                              const std::vector<WorkingView>& working, const MvsOptions& options) {
  const int n = static_cast<int>(views.size());
  const double min_angle = options.min_triangulation_angle_deg * M_PI / 180.0;
  std::vector<std::vector<int>> neighbors(n);

  // Index of sparse points: id -> (view, position) lists.
  std::unordered_map<int64_t, std::vector<std::pair<int, Eigen::Vector3d>>> observers;
  bool have_ids = false;
  for (int i = 0; i < n; ++i)
    for (size_t k = 0; k < views[i].point_ids.size(); ++k) {
      if (views[i].point_ids[k] < 0) continue;
      observers[views[i].point_ids[k]].emplace_back(i, views[i].points_in_world[k]);
      have_ids = true;
    }

  std::vector<std::vector<double>> score(n, std::vector<double>(n, 0.0));
  if (have_ids) {
    for (const auto& [id, obs] : observers)
      for (size_t a = 0; a < obs.size(); ++a)
        for (size_t b = a + 1; b < obs.size(); ++b) {
          const int i = obs[a].first, j = obs[b].first;
          if (i == j) continue;
          const double w =
              AngleWeight(TriangulationAngle(obs[a].second, working[i].center_in_world, working[j].center_in_world),
                          min_angle);
          score[i][j] += w;
          score[j][i] += w;
        }
  }
  tbb::parallel_for(0, n, [&](int i) {
    const WorkingView& ref = working[i];
    const bool use_ids = have_ids && !views[i].point_ids.empty();
    if (!use_ids) {
      // Frustum overlap: a grid of the reference's rays at five depths spread
      // evenly in inverse depth over its range, projected into the candidate; each
      // sample that lands inside scores its triangulation-angle weight.
      const Rigid3d world_from_ref = ref.cam_from_world.Inverse();
      std::vector<Eigen::Vector3d> samples;
      for (int level = 0; level < 5; ++level) {
        const double inv = 1.0 / ref.max_depth + (level + 0.5) / 5.0 * (1.0 / ref.min_depth - 1.0 / ref.max_depth);
        for (int gy = 0; gy < 6; ++gy)
          for (int gx = 0; gx < 8; ++gx) {
            const Eigen::Vector3d px((gx + 0.5) * ref.camera.width / 8.0, (gy + 0.5) * ref.camera.height / 6.0, 1.0);
            samples.push_back(world_from_ref * (ref.K_inv * px / inv));
          }
      }
      for (int j = 0; j < n; ++j) {
        if (j == i) continue;
        const WorkingView& src = working[j];
        double sum = 0.0;
        for (const auto& s : samples) {
          const Eigen::Vector3d pc = src.cam_from_world * s;
          if (pc.z() <= 1e-6) continue;
          const Eigen::Vector3d q = src.K * pc;
          const double u = q.x() / q.z(), v = q.y() / q.z();
          if (u < 0 || v < 0 || u > src.camera.width - 1 || v > src.camera.height - 1) continue;
          sum += AngleWeight(TriangulationAngle(s, ref.center_in_world, src.center_in_world), min_angle);
        }
        score[i][j] = sum / samples.size();
      }
    }
    std::vector<std::pair<double, int>> ranked;
    for (int j = 0; j < n; ++j)
      if (j != i && score[i][j] > 0) ranked.emplace_back(score[i][j], j);
    std::sort(ranked.begin(), ranked.end(), [](const auto& a, const auto& b) {
      return a.first != b.first ? a.first > b.first : a.second < b.second;
    });
    // Drop candidates far weaker than the best: they add noise, not evidence.
    for (const auto& [s, j] : ranked) {
      if (static_cast<int>(neighbors[i].size()) >= options.num_neighbors) break;
      if (s < 0.05 * ranked.front().first) break;
      neighbors[i].push_back(j);
    }
  });
  return neighbors;
}

}  // namespace dnd::mvs_internal
