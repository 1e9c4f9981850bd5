#pragma once
// Localising one query image against a loaded map bundle: global retrieval (top-k
// database images), 2D-2D matching lifted to 2D-3D through the database
// keypoint->point ids, PnP in LO-RANSAC with a minimal solver, then a Ceres
// refinement with a robust loss (DESIGN.md §6). The map stays in memory; Localize
// is const and thread-safe so the query service can call it concurrently.
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/features.h"
#include "core/rigid3.h"
#include "localize/absolute_pose.h"
#include "mapping/map_bundle.h"

namespace dnd {

struct LocalizerOptions {
  int top_k = 5;                     // database images retrieved (the paper's k)
  // A query not registered with the top_k images is tried once more with this many
  // (0 or <= top_k: no second attempt).
  int fallback_top_k = 20;
  // Query features, used as given whatever octave the map was built with: first
  // octave 0 for queries >= double_below_long_side (640) px on their longer side, the
  // doubled octave below (`dnd localize --query-first-octave`). Maps are built with
  // the doubled octave (MapBuildOptions::features); at 640x480 octave-0 queries
  // against them are faster at the same accuracy (TUM: 24/24 either way, see
  // docs/localize.md#sift-first-octave). max_features, the thresholds and
  // octave_layers should match what the map was built with.
  FeatureOptions features;
  double ratio_test = 0.8;           // Lowe ratio for 2D-2D matches
  double max_reprojection_px = 6.0;  // RANSAC inlier threshold, pixels
  int min_inliers = 20;              // below: not registered (a bad pose is worse than none)
  // A first RANSAC model with fewer than min_inliers but at least this many inliers
  // is kept as a tentative pose: active search re-matches around it, and the query
  // registers only if the re-estimated pose then has min_inliers (a wrong pose finds
  // few matches around it). Used only with active search; >= min_inliers = off.
  int min_tentative_inliers = 12;
  double min_inlier_ratio = 0.10;    // below: not registered
  int ransac_max_iterations = 10000;
  double ransac_confidence = 0.9999;
  uint64_t seed = 0;                 // RANSAC sampling seed (and FLANN forests)
  // Matching (localize/matching.h): mutual check and FLANN effort.
  bool mutual_check = true;
  int flann_trees = 4;               // randomised k-d trees per database image
  int flann_checks = 32;             // leaves visited per search of a database image's forest
  int flann_mutual_checks = 16;      // leaves visited per mutual-check search (0 = exact)
  // Query x database-image descriptor pairs up to which matching is exact (one
  // GEMM) instead of FLANN; 0 = always FLANN (see MatchingOptions).
  int64_t exhaustive_max_pairs = 1000000;
  bool parallel_matching = true;     // match the top-k images concurrently (TBB)
  // Ceres refinement after RANSAC (robust loss over all inliers, pixels).
  PoseRefinementOptions refinement;
  // A RANSAC pose whose refinement moves it more than this is rejected as unstable.
  double max_refinement_shift_m = 0.5;
  // Pose-guided re-matching ("active search", Sattler, Leibe & Kobbelt, ECCV 2012 /
  // TPAMI 2017): the map points seen by database images near the estimated pose are
  // projected into the query, each query keypoint is matched only against points
  // projected within a radius (ratio test among them), and the pose is re-estimated
  // on the enlarged set. It recovers correspondences that image-to-image matching
  // misses (frames half covered by people, where the first set is few and clustered).
  int active_search_rounds = 3;                 // 0 disables
  // Search window around each projection, as an angle (the pose's uncertainty;
  // converted with the query camera's focal length): the first round uses the
  // initial radius (the first pose can be well off when its correspondences are
  // clustered), each later round halves it down to active_search_radius_deg. At
  // TUM's 517 px focal length 4.5 and 1.15 deg are 41 and 10 px; at the synthetic
  // venue's 256 px, 20 and 5 px.
  double active_search_initial_radius_deg = 4.5;
  double active_search_radius_deg = 1.15;
  double active_search_ratio = 0.8;             // Lowe ratio between the two best points
  double active_search_max_descriptor_distance = 0.7;  // L2 on unit RootSIFT; lone candidates
  // The points searched: those of the retrieved images and of every database image
  // whose centre is within this distance of the hypothesis (a bound on the work in
  // large venues).
  double active_search_max_distance_m = 30.0;
  double active_search_ransac_px = 4.0;         // LO-RANSAC / inlier threshold on the new set
  // A query keypoint is compared only with the observations whose visual word (of
  // the retrieval vocabulary) is among its this many nearest words; 0 = all.
  int active_search_words = 3;
  // The first RANSAC's runner-up poses (distinct hypotheses) verified by active
  // search as well, when they explain at least this fraction of its best model's
  // inliers: a small, far patch of matches admits a second, flipped pose that MSAC
  // may prefer, while only the right one finds more matches around it.
  int ransac_alternatives = 2;
  // A first RANSAC model with at least this many inliers (and a stable refinement)
  // skips active search, whose gains are on queries with few, clustered matches: on
  // TUM (hundreds of inliers) it halves the CPU time after features and leaves the
  // accuracy as it is; 0 = always search.
  int active_search_skip_inliers = 150;
  double min_alternative_inlier_fraction = 0.5;
  bool Check(std::string* why) const;
};

struct LocalizationResult {
  bool registered = false;
  std::string reason;                 // why not registered (empty when registered)
  // Non-empty when the top_k attempt failed (its reason) and the result comes from
  // the wider fallback_top_k attempt.
  std::string fallback_reason;
  Rigid3d cam_from_world;             // valid only when registered
  std::vector<std::string> retrieved;  // database image names, best first
  std::vector<double> retrieval_scores;  // cosine similarity per retrieved image
  std::vector<int> matches_per_image;    // 2D-2D matches (ratio + mutual) per retrieved image
  int num_features = 0;               // query keypoints
  int num_matches = 0;                // 2D-3D correspondences after de-duplication
  int num_inliers = 0;
  double inlier_ratio = 0.0;
  double reprojection_error_px = 0.0;  // mean over inliers after refinement
  // Covariance of [w; t] with cam_from_world = (exp([w]x) R, t): rotation (rad,
  // left perturbation) then translation (m); see PoseRefinementReport.
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Zero();  // [rot(rad); t(m)]
  int ransac_trials = 0;
  int active_search_matches = 0;      // correspondences found by pose-guided re-matching (last round)
  int active_search_rounds = 0;       // rounds whose pose was kept
  std::map<std::string, double> timing_ms;  // features, retrieval, matching, ransac, refinement, total
  std::string Summary() const;  // one line
  nlohmann::json ToJson() const;
};

class Localizer {
 public:
  virtual ~Localizer() = default;
  // `image` is 8-bit BGR at the camera's resolution; `camera` may be distorted.
  // Throws InputError when the image is empty or its size differs from the camera.
  virtual LocalizationResult Localize(const cv::Mat& image, const Camera& camera) const = 0;
  // The same from features already extracted with options.features (benchmarks,
  // callers that also need the features); timing_ms["features"] is then 0.
  virtual LocalizationResult LocalizeFeatures(const Features& features, const Camera& camera) const = 0;
  // Throws InputError when the map has no retrieval index or no images.
  static std::unique_ptr<Localizer> Create(std::shared_ptr<const MapBundle> map,
                                           const LocalizerOptions& options);
};

}  // namespace dnd
