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
#include "localize/active_search.h"
#include "localize/matching.h"
#include "mapping/map_bundle.h"

namespace dnd {

// Checks a registered pose must pass (localize/internal/verify_pose.h): each gives a
// score in [0, 1] (1 = no doubt) and the pose's confidence is the lowest of them; a
// pose below min_confidence is refused, the reason naming that check. Measured in
// docs/localize.md#pose-verification.
struct PoseVerificationOptions {
  // Refused below this confidence (0 = never refuse; the scores are still reported).
  double min_confidence = 0.5;
  // Inlier count: score inliers / good_inliers.
  int good_inliers = 40;
  // Spread: the image cut into grid_cols x grid_rows cells; the share of the cells
  // holding a query keypoint that also hold an inlier; score spread / good_spread,
  // refused (0.5) under 0.15: over tiny 1-8 and small 1-5, both map sources, the
  // poses under 0.16 were all but one (0.14 m) more than 0.5 m off, the first within
  // (0.1 m, 1 deg) at 0.18 (0.25 let small seed 3 sfm's 0.63 m pose through at 0.125).
  int grid_cols = 8;
  int grid_rows = 6;
  double good_spread = 0.3;
  // Competitor: a pose from the correspondences the pose does not explain (another
  // retrieved place: a repeated shop front, a twin corridor) that differs by more
  // than these, searched by active search like the pose and scored as the rival
  // below, without its allowance for well-supported poses (until session 27 it was
  // scored by its inliers on the first correspondences against the pose's, which
  // refused a correct venue pose at 11 against 12 that re-matched 112 against 10).
  double competitor_min_distance_m = 0.5;
  double competitor_min_rotation_deg = 5.0;
  int competitor_min_inliers = 8;            // a competitor with fewer is no competitor
  // A competitor whose camera centre is farther than this from every database
  // camera is no place of the venue but a degenerate fit of a few correspondences
  // (small seeds 4 / 5: 155-235 m away, refusing correct poses).
  double competitor_max_database_distance_m = 10.0;
  // Rival: the best other minimum of the reprojection cost on the same merged
  // correspondences (beyond the distances above; a far wall with few near points
  // lets a rotation trade for a translation), searched by active search like the
  // pose; the one re-matching more points is the pose. With n and m the two
  // counts, the margin z = (n - m) / sqrt(n + m) is in Poisson standard deviations;
  // score z / rival_good_margin_sigma: 0.5, the default refusal, at z = 1.645, a
  // one-sided test at the 5 % level that the pose re-matches more than its rival.
  double rival_good_margin_sigma = 3.29;
  // A well-supported pose (at least rival_strong_inliers inliers covering at least
  // rival_strong_spread of the keypoint cells) must only not re-match fewer points
  // than its rival: its score is 0.5 at z = 0 instead of z = 1.645. The correct
  // poses the one-sided test refused had 46-144 inliers over 0.26-0.46 of the
  // cells; the wrong ones it caught, all but two, had fewer than 45 or under 0.2.
  int rival_strong_inliers = 45;
  double rival_strong_spread = 0.25;
  bool find_rival = true;
  // The rival is also searched from four starts this far sideways (camera x and
  // y, both ways) with the turn that keeps the inliers' median-depth point on its
  // pixel (internal::SlideStarts): a far wall lets such a step trade for a turn, and
  // a better minimum along that valley explains too few of the first
  // correspondences for the excluding RANSAC to find it (tiny seed 2 sfm
  // q00/000002: 0.86 m off, the slide's rival re-matches 115 points against 91).
  // 1 m by default (`dnd localize --rival-slide M`, 0 = off): on tiny sfm maps it
  // refused 6 of 17 wrong poses over six builds and one pose within (0.1 m, 1 deg)
  // (41 inliers, its slide rival 42); on tiny and small depth maps, small sfm maps,
  // TUM and Bonn it changed no pose.
  // Its one cost seen: PartitionedMap's first served query (tiny, 0.14 m / 0.6 deg
  // from the truth) is refused, a slide rival 0.78 m away re-matching 128 points
  // against 107 (docs/localize.md, "The slide rival by default").
  double rival_slide_m = 1.0;
  // Render check: the points of the database images near the pose (centre within
  // render_max_distance_m, optical axis within render_max_angle_deg, the nearest
  // render_images of them) projected into the query; their grey levels and the
  // query's at the projections, each standardised (median, MAD), agree within
  // render_tolerance_sd; score (share - render_chance) / (render_good - render_chance).
  // Needs the image (Localize); LocalizeFeatures skips it. Skipped, too, when fewer
  // than render_min_points project.
  double render_max_distance_m = 3.0;
  double render_max_angle_deg = 45.0;
  int render_images = 3;
  int render_min_points = 30;
  double render_tolerance_sd = 0.5;
  double render_chance = 0.25;
  double render_good = 0.5;
  // Whether the render score takes part in the confidence. Off: on the crowded
  // synthetic queries correct poses agree at chance level (0.25-0.33: people cover
  // the map), so it is reported (PoseVerification::render_*) but refuses nothing.
  bool render_in_confidence = false;
  // Covariance: score from the 1-sigma camera-centre uncertainty, 1 at or below
  // good_sigma_m, 0 at bad_sigma_m (0.5 m refused a correct pose of tiny seed 8 at
  // a 1-sigma of 0.42 m; 0.45, which would refuse tiny seed 2 sfm's 0.86 m pose at
  // 0.29 m, leaves FarWall's hall one registered query of nine).
  double good_sigma_m = 0.1;
  double bad_sigma_m = 1.0;
  bool Check(std::string* why) const;
};

// Which database images a query is matched against (the retrieval's shortlist;
// the index itself is built with RetrievalOptions when the map is).
struct ShortlistOptions {
  int top_k = 5;  // database images retrieved (the paper's k)
  // A query not registered with the top_k images is tried once more with this many
  // (0 or <= top_k: no second attempt).
  int fallback_top_k = 20;
  bool Check(std::string* why) const;
};

// The localiser's RANSAC, before the stage's own defaults: its runner-up poses
// (ransac.max_alternatives, used only with active search) are verified too.
inline AbsolutePoseOptions LocalizerPoseDefaults() {
  AbsolutePoseOptions pose;
  pose.ransac.max_alternatives = 2;
  return pose;
}

// One struct per stage (STYLE.md §3); the stage structs are the ones their
// functions take, so nothing is copied field by field.
struct LocalizerOptions {
  // Query features, used as given whatever octave the map was built with: first
  // octave 0 for queries >= double_below_long_side (640) px on their longer side, the
  // doubled octave below (`dnd localize --query-first-octave`). Maps are built with
  // the doubled octave (MapBuildOptions::features); at 640x480 octave-0 queries
  // against them are faster at the same accuracy (TUM: 24/24 either way, see
  // docs/localize.md#sift-first-octave). max_features, the thresholds and
  // octave_layers should match what the map was built with.
  FeatureOptions features;
  // Take the detection settings a map and its queries must share (contrast
  // threshold, edge threshold, octave layers, the adaptive detection's target and
  // floor) from the map's manifest (RecordedFeatureOptions) when it records them,
  // over those in `features`; the octave choice stays the localiser's.
  bool features_from_map = true;
  // A query extracted at octave 0 (FeatureOptions::FirstOctaveFor) that neither
  // registers nor is refused by the verification is extracted again at the doubled
  // octave (-1) and localised once more against its top_k images (not the wider
  // fallback_top_k: there the retry registered a wrong pose on `small`); it counts
  // only with verification.good_inliers inliers. On a crowded 640x480 view the
  // background left between people gives too few keypoints at octave 0. Queries
  // that register are extracted once, at the cheaper octave
  // (docs/localize.md#the-doubled-octave-retry).
  bool doubled_octave_retry = true;
  // The retry counts only with at least this many inliers (and min_inliers): its
  // 2-3x the keypoints have more chances to fit a wrong place. Over tiny, small and
  // venue seed 1 the correct retries had 84-429 inliers, the wrong ones 21-70
  // (docs/localize.md#the-doubled-octave-retry: 40, the verification's good count,
  // let three through at 45-68 with a 1,024-word ranking vocabulary).
  int retry_min_inliers = 80;
  ShortlistOptions retrieval;
  // 2D-2D matching of the query against each retrieved image (ratio test, mutual
  // check, FLANN effort). matching.seed seeds the query's forest; database image i
  // gets matching.seed + 1000003 (i + 1).
  MatchingOptions matching;
  bool parallel_matching = true;  // match the top-k images (and active search's keypoints) concurrently (TBB)
  // P3P LO-RANSAC: ransac.max_error is the inlier threshold (pixels) of the
  // image-to-image correspondences, ransac.max_iterations / confidence bound every
  // RANSAC of the localiser (each capped further, see localize/internal/pose_steps.h),
  // ransac.seed seeds them (each search its own offset from it).
  AbsolutePoseOptions pose = LocalizerPoseDefaults();
  int min_inliers = 20;  // below: not registered (a bad pose is worse than none)
  // A first RANSAC model with fewer than min_inliers but at least this many inliers
  // is kept as a tentative pose: active search re-matches around it, and the query
  // registers only if the re-estimated pose then has min_inliers (a wrong pose finds
  // few matches around it). Used only with active search; >= min_inliers = off.
  int min_tentative_inliers = 12;
  double min_inlier_ratio = 0.10;  // below: not registered
  // Ceres refinement after RANSAC (robust loss over all inliers, pixels).
  PoseRefinementOptions refinement;
  // A RANSAC pose whose refinement moves it more than this is rejected as unstable.
  double max_refinement_shift_m = 0.5;
  ActiveSearchOptions active_search;
  PoseVerificationOptions verification;
  bool Check(std::string* why) const;
};

// What PoseVerificationOptions' checks found for the pose of a query (also for a
// pose they refused). Scores are in [0, 1]; -1 = not checked.
struct PoseVerification {
  bool checked = false;
  double confidence = 0.0;          // the lowest score
  std::string weakest;              // the check that gave it: inliers|spread|competitor|render|covariance
  double inlier_score = -1, spread_score = -1, competitor_score = -1, render_score = -1, covariance_score = -1;
  double spread = 0.0;              // share of keypoint cells with an inlier
  int competitor_inliers = 0;       // best pose elsewhere (0 = none found)
  int pose_inliers_first = 0;       // the pose's inliers on the merged image-to-image correspondences
  int competitor_pose_inliers = 0;  // the pose's inliers, counted as the competitor's are
  // "elsewhere": from the correspondences the pose does not explain (inliers on the
  // merged ones); "rival": another minimum on the same ones (re-matched points,
  // PoseVerificationOptions::rival_good_margin_sigma); empty: none.
  std::string competitor_kind;
  double competitor_distance_m = 0.0, competitor_rotation_deg = 0.0;
  // The two competitor checks apart (the score above is the lower): -1 = not run.
  double elsewhere_score = -1, rival_score = -1;
  // The rival (PoseVerificationOptions::find_rival) when one was found, whether or
  // not it gave the competitor score: its re-matched points against the pose's.
  int rival_inliers = 0, rival_pose_inliers = 0;
  double rival_distance_m = 0.0, rival_rotation_deg = 0.0;
  int render_points = 0;            // projected points compared
  double render_agreement = -1;     // share agreeing
  std::string Describe() const;     // the weakest check in words
  nlohmann::json ToJson() const;
};

struct LocalizationResult {
  bool registered = false;
  std::string reason;                 // why not registered (empty when registered)
  // Non-empty when the top_k attempt failed (its reason) and the result comes from
  // the wider fallback_top_k attempt, or, prefixed "octave 0: ", when the octave-0
  // features failed (LocalizerOptions::doubled_octave_retry) and the result comes from
  // the doubled octave's.
  std::string fallback_reason;
  int query_first_octave = 0;         // of the features the result comes from (Localize only)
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
  // Confidence of the pose (PoseVerification::confidence): 0 when not registered
  // for any other reason than the checks.
  double confidence = 0.0;
  PoseVerification verification;
  // A pose refused by the verification (reason starts with "low confidence"):
  // kept for diagnosis, never to be used.
  bool refused_pose_valid = false;
  Rigid3d refused_pose;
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
