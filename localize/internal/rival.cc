#include "localize/internal/rival.h"

#include <algorithm>
#include <string>

#include "localize/internal/pose_steps.h"

namespace dnd::internal {

namespace {

// Within the competitor distance and rotation of each other: the same place.
bool SamePlace(const PoseVerificationOptions& o, const Rigid3d& a, const Rigid3d& b) {
  return CenterErrorM(a, b) <= o.competitor_min_distance_m && RotationErrorDeg(a, b) <= o.competitor_min_rotation_deg;
}

// The pose `ransac_options`' RANSAC finds on these correspondences, refined twice,
// kept when it has at least `weakest` inliers before and after and its refinement
// stays away from `pose`.
std::optional<Rigid3d> RefinedPoseAwayFrom(const LocalizerOptions& options, const AbsolutePoseOptions& ransac_options,
                                           const Camera& camera, const std::vector<Eigen::Vector2d>& pixels,
                                           const std::vector<Eigen::Vector3d>& points, const Rigid3d& pose,
                                           int weakest) {
  const AbsolutePoseReport found = EstimateAbsolutePose(camera, pixels, points, ransac_options);
  if (!found.success || found.num_inliers < weakest) return std::nullopt;
  Rigid3d other = found.cam_from_world;
  std::vector<char> inliers = found.inlier_mask;
  PoseRefinementReport refined;
  std::string why;
  if (!RefineTwice(camera, pixels, points, options.pose.ransac.max_error, options.refinement, &other, &inliers,
                   &refined, &why)) {
    return std::nullopt;
  }
  if (SamePlace(options.verification, other, pose)) return std::nullopt;
  if (std::count(inliers.begin(), inliers.end(), 1) < weakest) return std::nullopt;
  return other;
}

}  // namespace

std::optional<Rigid3d> FindRival(const LocalizerOptions& options, const AbsolutePoseOptions& pose_options,
                                 const Camera& camera, const std::vector<Eigen::Vector2d>& pixels,
                                 const std::vector<Eigen::Vector3d>& points, const Rigid3d& pose) {
  const PoseVerificationOptions& o = options.verification;
  const int own = CountInliers(camera, pose, pixels, points, options.pose.ransac.max_error);
  const int weakest = std::max(o.competitor_min_inliers, own / 2);
  if (static_cast<int>(pixels.size()) < weakest) return std::nullopt;
  AbsolutePoseOptions elsewhere = pose_options;
  elsewhere.ransac.seed = pose_options.ransac.seed + 32452843ull;
  elsewhere.ransac.max_alternatives = 0;
  elsewhere = WithIterationCap(elsewhere, weakest, pixels.size());
  elsewhere.excluded_pose = pose;
  elsewhere.exclusion_center_distance_m = o.competitor_min_distance_m;
  elsewhere.exclusion_rotation_deg = o.competitor_min_rotation_deg;
  return RefinedPoseAwayFrom(options, elsewhere, camera, pixels, points, pose, weakest);
}

std::optional<Rigid3d> FindElsewhere(const LocalizerOptions& options, const AbsolutePoseOptions& pose_options,
                                     const Camera& camera, const std::vector<Eigen::Vector2d>& pixels,
                                     const std::vector<Eigen::Vector3d>& points, const Rigid3d& pose,
                                     std::vector<Eigen::Vector2d>* rest_pixels,
                                     std::vector<Eigen::Vector3d>* rest_points) {
  const PoseVerificationOptions& o = options.verification;
  const std::vector<char> explained = InlierMask(camera, pose, pixels, points, options.pose.ransac.max_error);
  for (size_t i = 0; i < explained.size(); ++i) {
    if (explained[i]) continue;
    rest_pixels->push_back(pixels[i]);
    rest_points->push_back(points[i]);
  }
  if (static_cast<int>(rest_pixels->size()) < o.competitor_min_inliers) return std::nullopt;
  AbsolutePoseOptions rest_options = pose_options;
  rest_options.ransac.seed = pose_options.ransac.seed + 15485863ull;
  rest_options.ransac.max_alternatives = 0;
  rest_options = WithIterationCap(rest_options, o.competitor_min_inliers, rest_pixels->size());
  return RefinedPoseAwayFrom(options, rest_options, camera, *rest_pixels, *rest_points, pose,
                             o.competitor_min_inliers);
}

std::vector<Rigid3d> SlideStarts(const Rigid3d& pose, const std::vector<Eigen::Vector3d>& points_in_world,
                                 double step_m) {
  std::vector<double> depths;
  for (const Eigen::Vector3d& p : points_in_world) {
    const double z = (pose * p).z();
    if (z > 0) depths.push_back(z);
  }
  if (depths.empty() || !(step_m > 0)) return {};
  std::nth_element(depths.begin(), depths.begin() + depths.size() / 2, depths.end());
  const double depth = depths[depths.size() / 2];
  const Eigen::Quaterniond world_from_cam = pose.rotation.conjugate();
  const Eigen::Vector3d center = CameraCenterInWorld(pose);
  const Eigen::Vector3d pivot = center + depth * (world_from_cam * Eigen::Vector3d::UnitZ());
  std::vector<Rigid3d> starts;
  for (const int axis : {0, 1}) {
    for (const double sign : {1.0, -1.0}) {
      const Eigen::Vector3d moved = center + sign * step_m * (world_from_cam * Eigen::Vector3d::Unit(axis));
      // The turn that takes the pivot's new direction back to its old one, in the
      // camera: R' = R Q with Q (world) rotating (pivot - moved) onto (pivot - center).
      const Eigen::Quaterniond turn = Eigen::Quaterniond::FromTwoVectors(pivot - moved, pivot - center);
      const Eigen::Quaterniond rotation = (pose.rotation * turn).normalized();
      starts.emplace_back(rotation, -(rotation * moved));
    }
  }
  return starts;
}

namespace {

// The correspondences active search finds around `pose` at the final radius that
// `pose` explains at the active-search threshold.
int ReMatchedSupport(const LocalizerOptions& options, const Camera& camera, const MatchAround& match,
                     const Rigid3d& pose) {
  std::vector<Eigen::Vector2d> pixels;
  std::vector<Eigen::Vector3d> points;
  match(pose, SearchRadiusPx(camera, options.active_search.radius_deg), &pixels, &points);
  return CountInliers(camera, pose, pixels, points, options.active_search.ransac_px);
}

}  // namespace

Rivals SearchRival(const LocalizerOptions& options, const AbsolutePoseOptions& pose_options, const Camera& camera,
                   const MatchAround& match, const std::vector<Eigen::Vector2d>& pixels,
                   const std::vector<Eigen::Vector3d>& points, const Hypothesis& chosen, bool chosen_searched) {
  const PoseVerificationOptions& vo = options.verification;
  enum Kind : char { kExcluded, kSlid };
  std::vector<Hypothesis> challengers;
  std::vector<Kind> kinds;  // per challenger
  if (const std::optional<Rigid3d> other = FindRival(options, pose_options, camera, pixels, points, chosen.pose)) {
    challengers.push_back(
        {*other, pixels, points, InlierMask(camera, *other, pixels, points, options.pose.ransac.max_error), {}});
    kinds.push_back(kExcluded);
  }
  std::vector<Eigen::Vector2d> inlier_pixels;
  std::vector<Eigen::Vector3d> inlier_points;
  SelectInliers(chosen.pixels, chosen.points, chosen.inliers, &inlier_pixels, &inlier_points);
  for (const Rigid3d& start : SlideStarts(chosen.pose, inlier_points, vo.rival_slide_m)) {
    // Only a start still in the valley, explaining half of the pose's inliers as
    // FindRival's rival must: from anywhere else the search would be a fresh
    // localisation (and on TUM's near walls it cost ~50 ms CPU per query).
    const int kept = CountInliers(camera, start, inlier_pixels, inlier_points, options.active_search.ransac_px);
    if (2 * kept < static_cast<int>(inlier_pixels.size())) continue;
    challengers.push_back({start, chosen.pixels, chosen.points,
                           InlierMask(camera, start, chosen.pixels, chosen.points, options.pose.ransac.max_error), {}});
    kinds.push_back(kSlid);
  }
  if (challengers.empty()) return {};
  Hypothesis own = chosen;
  if (!chosen_searched) SearchAround(options, pose_options, camera, match, &own);
  Rivals best;
  for (size_t k = 0; k < challengers.size(); ++k) {
    Hypothesis& challenger = challengers[k];
    SearchAround(options, pose_options, camera, match, &challenger);
    if (kinds[k] == kSlid && challenger.rounds == 0) continue;
    if (SamePlace(vo, challenger.pose, own.pose)) continue;
    Rival& kind = kinds[k] == kSlid ? best.slid : best.excluded;
    if (!kind.found || challenger.kept_inliers > kind.inliers) {
      kind = Rival{true, challenger.pose, challenger.kept_inliers, own.kept_inliers};
    }
  }
  return best;
}

Rival SearchElsewhere(const LocalizerOptions& options, const AbsolutePoseOptions& pose_options, const Camera& camera,
                      const MatchAround& match, const std::vector<Eigen::Vector2d>& pixels,
                      const std::vector<Eigen::Vector3d>& points, const Rigid3d& pose) {
  Hypothesis elsewhere;
  const std::optional<Rigid3d> found =
      FindElsewhere(options, pose_options, camera, pixels, points, pose, &elsewhere.pixels, &elsewhere.points);
  if (!found) return {};
  elsewhere.pose = *found;
  elsewhere.inliers =
      InlierMask(camera, elsewhere.pose, elsewhere.pixels, elsewhere.points, options.pose.ransac.max_error);
  SearchAround(options, pose_options, camera, match, &elsewhere);
  if (SamePlace(options.verification, elsewhere.pose, pose)) return {};
  // Not the kept inliers: those include the first correspondences, which favour the
  // place retrieval gave more images of (the twin fronts: 381 against 264 for two
  // places that look the same); what each re-matches at its own pose does not.
  return Rival{true, elsewhere.pose, ReMatchedSupport(options, camera, match, elsewhere.pose),
               ReMatchedSupport(options, camera, match, pose)};
}

}  // namespace dnd::internal
