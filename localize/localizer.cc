#include "localize/localizer.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <unordered_map>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "core/error.h"
#include "core/ransac.h"
#include "core/timer.h"
#include "localize/absolute_pose.h"
#include "localize/matching.h"
#include "localize/retrieval.h"

namespace dnd {

bool PoseVerificationOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) { if (why) *why = "verification." + m; return false; };
  if (!(min_confidence >= 0 && min_confidence <= 1)) return fail("min_confidence must be in [0, 1]");
  if (good_inliers < 1) return fail("good_inliers must be >= 1");
  if (grid_cols < 1 || grid_rows < 1) return fail("grid_cols and grid_rows must be >= 1");
  if (!(good_spread > 0 && good_spread <= 1)) return fail("good_spread must be in (0, 1]");
  if (!(competitor_min_distance_m > 0)) return fail("competitor_min_distance_m must be > 0");
  if (!(competitor_min_rotation_deg > 0)) return fail("competitor_min_rotation_deg must be > 0");
  if (competitor_min_inliers < 4) return fail("competitor_min_inliers must be >= 4");
  if (!(rival_good_margin_sigma > 0)) return fail("rival_good_margin_sigma must be > 0");
  if (!(full_score_competitor_ratio >= 0 && full_score_competitor_ratio < 1)) {
    return fail("full_score_competitor_ratio must be in [0, 1)");
  }
  if (!(render_max_distance_m > 0)) return fail("render_max_distance_m must be > 0");
  if (!(render_max_angle_deg > 0 && render_max_angle_deg <= 180)) return fail("render_max_angle_deg must be in (0, 180]");
  if (render_images < 1) return fail("render_images must be >= 1");
  if (render_min_points < 1) return fail("render_min_points must be >= 1");
  if (!(render_tolerance_sd > 0)) return fail("render_tolerance_sd must be > 0");
  if (!(render_chance >= 0 && render_good > render_chance && render_good <= 1)) {
    return fail("render_chance and render_good must satisfy 0 <= chance < good <= 1");
  }
  if (!(good_sigma_m > 0 && bad_sigma_m > good_sigma_m)) return fail("need 0 < good_sigma_m < bad_sigma_m");
  return true;
}

std::string PoseVerification::Describe() const {
  if (!checked) return "not checked";
  if (weakest == "inliers") return fmt::format("inlier score {:.2f}", inlier_score);
  if (weakest == "spread") return fmt::format("inliers cover {:.0f}% of the keypoint cells", 100.0 * spread);
  if (weakest == "competitor" && competitor_kind == "rival") {
    return fmt::format("ambiguous: another pose {:.2f} m / {:.1f} deg away, from the same matches, re-matches {} points "
                       "against this pose's {}",
                       competitor_distance_m, competitor_rotation_deg, competitor_inliers, competitor_pose_inliers);
  }
  if (weakest == "competitor") {
    return fmt::format("ambiguous: a pose {:.2f} m / {:.1f} deg away explains {} of the same matches against {}",
                       competitor_distance_m, competitor_rotation_deg, competitor_inliers, competitor_pose_inliers);
  }
  if (weakest == "render") {
    return fmt::format("the map rendered at the pose disagrees with the image ({:.0f}% of {} points agree)",
                       100.0 * render_agreement, render_points);
  }
  if (weakest == "covariance") return fmt::format("covariance score {:.2f}", covariance_score);
  return weakest;
}

nlohmann::json PoseVerification::ToJson() const {
  nlohmann::json j = {{"checked", checked},
                      {"confidence", confidence},
                      {"weakest", weakest},
                      {"scores",
                       {{"inliers", inlier_score},
                        {"spread", spread_score},
                        {"competitor", competitor_score},
                        {"render", render_score},
                        {"covariance", covariance_score}}},
                      {"spread", spread},
                      {"competitor_inliers", competitor_inliers},
                      {"pose_inliers_first", pose_inliers_first},
                      {"competitor_pose_inliers", competitor_pose_inliers},
                      {"competitor_kind", competitor_kind},
                      {"render_points", render_points},
                      {"render_agreement", render_agreement}};
  if (competitor_inliers > 0) {
    j["competitor_distance_m"] = competitor_distance_m;
    j["competitor_rotation_deg"] = competitor_rotation_deg;
  }
  return j;
}

bool ShortlistOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) { if (why) *why = "retrieval." + m; return false; };
  if (top_k < 1) return fail("top_k must be >= 1");
  if (fallback_top_k < 0) return fail("fallback_top_k must be >= 0");
  return true;
}

bool LocalizerOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) { if (why) *why = m; return false; };
  std::string sub;
  if (!features.Check(&sub)) return fail(sub);
  if (!retrieval.Check(&sub)) return fail(sub);
  if (!matching.Check(&sub)) return fail("matching." + sub);
  if (!pose.Check(&sub)) return fail("pose." + sub);
  if (!(pose.ransac.max_error > 0)) return fail("pose.ransac.max_error must be > 0");
  if (min_inliers < 4) return fail("min_inliers must be >= 4");
  if (min_tentative_inliers < 4) return fail("min_tentative_inliers must be >= 4");
  if (!(min_inlier_ratio >= 0 && min_inlier_ratio <= 1)) return fail("min_inlier_ratio must be in [0, 1]");
  if (!refinement.Check(&sub)) return fail(sub);
  if (!(max_refinement_shift_m > 0)) return fail("max_refinement_shift_m must be > 0");
  if (!active_search.Check(&sub)) return fail(sub);
  if (!verification.Check(&sub)) return fail(sub);
  return true;
}

std::string LocalizationResult::Summary() const {
  const auto total = timing_ms.find("total");
  const double ms = total == timing_ms.end() ? 0.0 : total->second;
  if (!registered) {
    return fmt::format("not registered: {} ({} matches, {} inliers, {:.1f} ms)", reason, num_matches,
                       num_inliers, ms);
  }
  return fmt::format("registered: confidence {:.2f}, {} / {} inliers ({:.0f}%), {:.2f} px, active search {} matches ({} rounds kept), "
                     "1-sigma {:.2f} deg {:.3f} m, {:.1f} ms",
                     confidence, num_inliers, num_matches, 100.0 * inlier_ratio, reprojection_error_px, active_search_matches,
                     active_search_rounds,
                     std::sqrt(std::max(0.0, covariance.topLeftCorner<3, 3>().trace())) * 180.0 / M_PI,
                     std::sqrt(std::max(0.0, covariance.bottomRightCorner<3, 3>().trace())), ms);
}

nlohmann::json LocalizationResult::ToJson() const {
  nlohmann::json j;
  j["registered"] = registered;
  if (!registered) j["reason"] = reason;
  if (registered) {
    j["pose"] = {{"qw", cam_from_world.rotation.w()}, {"qx", cam_from_world.rotation.x()},
                 {"qy", cam_from_world.rotation.y()}, {"qz", cam_from_world.rotation.z()},
                 {"tx", cam_from_world.translation.x()}, {"ty", cam_from_world.translation.y()},
                 {"tz", cam_from_world.translation.z()}};
    // 1-sigma summaries of the covariance: rotation (deg) and camera centre (m) are
    // what a user checks; the full 6x6 follows row-major.
    const double rot_sigma = std::sqrt(std::max(0.0, covariance.topLeftCorner<3, 3>().trace()));
    const double t_sigma = std::sqrt(std::max(0.0, covariance.bottomRightCorner<3, 3>().trace()));
    j["rotation_sigma_deg"] = rot_sigma * 180.0 / M_PI;
    j["translation_sigma_m"] = t_sigma;
    std::vector<double> cov(covariance.data(), covariance.data() + 36);  // symmetric
    j["covariance"] = cov;
  }
  nlohmann::json retrieved_json = nlohmann::json::array();
  for (size_t i = 0; i < retrieved.size(); ++i) {
    nlohmann::json r = {{"image", retrieved[i]}};
    if (i < retrieval_scores.size()) r["score"] = retrieval_scores[i];
    if (i < matches_per_image.size()) r["matches"] = matches_per_image[i];
    retrieved_json.push_back(r);
  }
  j["retrieved"] = retrieved_json;
  j["confidence"] = confidence;
  if (verification.checked) j["verification"] = verification.ToJson();
  if (refused_pose_valid) {
    j["refused_pose"] = {{"qw", refused_pose.rotation.w()}, {"qx", refused_pose.rotation.x()},
                         {"qy", refused_pose.rotation.y()}, {"qz", refused_pose.rotation.z()},
                         {"tx", refused_pose.translation.x()}, {"ty", refused_pose.translation.y()},
                         {"tz", refused_pose.translation.z()}};
  }
  if (!fallback_reason.empty()) j["fallback_reason"] = fallback_reason;
  j["features"] = num_features;
  j["matches"] = num_matches;
  j["inliers"] = num_inliers;
  j["inlier_ratio"] = inlier_ratio;
  j["reprojection_error_px"] = reprojection_error_px;
  j["ransac_trials"] = ransac_trials;
  j["active_search_matches"] = active_search_matches;
  j["active_search_rounds"] = active_search_rounds;
  j["timing_ms"] = timing_ms;
  return j;
}

namespace {

// A unit RootSIFT row; Eigen vectorises the fixed-size distance (a plain float
// loop is not, without -ffast-math).
using Descriptor128 = Eigen::Map<const Eigen::Matrix<float, 128, 1>>;

// One database image as the matcher needs it: only keypoints that see a 3D point
// (the others cannot give 2D-3D correspondences and would only dilute the ratio test).
struct DatabaseEntry {
  std::vector<int32_t> point_ids;  // per indexed row
  std::vector<int> words;          // nearest visual word per indexed row (active search)
  std::unique_ptr<DescriptorIndex> index;
};

// The grey query image for the render check, smoothed over 3x3 pixels (a map
// point's colour is its keypoint's pixel in a database image; the projection
// lands within a pixel or two of it).
struct RenderImage {
  cv::Mat grey;  // CV_8U; empty = no render check
};
RenderImage MakeRenderImage(const cv::Mat* image) {
  RenderImage render;
  if (!image || image->empty()) return render;
  cv::Mat grey;
  if (image->channels() == 3) cv::cvtColor(*image, grey, cv::COLOR_BGR2GRAY);
  else if (image->channels() == 4) cv::cvtColor(*image, grey, cv::COLOR_BGRA2GRAY);
  else grey = *image;
  cv::blur(grey, render.grey, cv::Size(3, 3));
  return render;
}

class LocalizerImpl : public Localizer {
 public:
  LocalizerImpl(std::shared_ptr<const MapBundle> map, const LocalizerOptions& options)
      : map_(std::move(map)), options_(options) {
    retrieval_ = LoadRetrievalIndex(*map_);
    const int num_points = static_cast<int>(map_->points.size());
    database_.resize(map_->images.size());
    for (const MapImage& image : map_->images) {
      if (image.descriptors.rows != static_cast<int>(image.point_ids.size()) ||
          (!image.descriptors.empty() && (image.descriptors.cols != 128 || image.descriptors.type() != CV_8U))) {
        throw InputError("images.bin", 0,
                         "database image '" + image.name + "' has inconsistent descriptors / point ids");
      }
    }
    // The forests are built in parallel; each has its own seed, so the result does
    // not depend on the order or the thread that builds it.
    tbb::parallel_for(size_t(0), map_->images.size(), [&](size_t i) {
      const MapImage& image = map_->images[i];
      Features subset;
      DatabaseEntry& entry = database_[i];
      std::vector<int> rows;
      for (int r = 0; r < static_cast<int>(image.point_ids.size()); ++r) {
        const int32_t id = image.point_ids[r];
        if (id >= 0 && id < num_points) rows.push_back(r);
      }
      subset.descriptors.create(static_cast<int>(rows.size()), 128, CV_8U);
      for (size_t k = 0; k < rows.size(); ++k) {
        image.descriptors.row(rows[k]).copyTo(subset.descriptors.row(static_cast<int>(k)));
        entry.point_ids.push_back(image.point_ids[rows[k]]);
      }
      MatchingOptions per_image = options_.matching;
      per_image.seed = options_.matching.seed + 1000003ull * (i + 1);
      if (options_.active_search.words > 0) entry.words = retrieval_->NearestWords(subset.descriptors, 1);
      entry.index = DescriptorIndex::ForDatabase(
          subset.descriptors.empty() ? cv::Mat(0, 128, CV_32F) : subset.DescriptorsFloat(), per_image);
    });
    for (const MapImage& image : map_->images) image_centers_.push_back(CameraCenterInWorld(image.cam_from_world));
  }

  LocalizationResult Localize(const cv::Mat& image, const Camera& camera) const override {
    if (image.empty()) throw InputError("query image is empty or could not be decoded");
    if (image.cols != camera.width || image.rows != camera.height) {
      throw InputError(fmt::format("query image is {}x{} but its camera is {}x{}", image.cols,
                                   image.rows, camera.width, camera.height));
    }
    if (image.depth() != CV_8U) throw InputError("query image must be 8-bit");
    Timer timer;
    const Features features = ExtractRootSift(image, options_.features);
    const double features_ms = timer.ElapsedMs();
    LocalizationResult result = LocalizeWith(features, camera, &image);
    result.timing_ms["features"] = features_ms;
    result.timing_ms["total"] += features_ms;
    return result;
  }

  LocalizationResult LocalizeFeatures(const Features& features, const Camera& camera) const override {
    return LocalizeWith(features, camera, nullptr);
  }

 private:
  // `image` (may be null) is the query image, for the render check.
  LocalizationResult LocalizeWith(const Features& features, const Camera& camera, const cv::Mat* image) const {
    camera.Validate("query camera");
    Timer total;
    if (features.keypoints.size() < 4) {
      LocalizationResult result = EmptyResult(features);
      result.reason = "too few features in the query image";
      result.timing_ms["total"] = total.ElapsedMs();
      return result;
    }
    // 1. Retrieval, ranked as far as the fallback may need.
    Timer stage;
    const std::vector<RetrievalMatch> ranked =
        retrieval_->Query(features.descriptors, std::max(options_.retrieval.top_k, options_.retrieval.fallback_top_k));
    const double retrieval_ms = stage.ElapsedMs();
    stage.Restart();
    const cv::Mat query_float = features.DescriptorsFloat();
    const std::unique_ptr<DescriptorIndex> query_index = DescriptorIndex::ForQuery(query_float, options_.matching);
    const double query_index_ms = stage.ElapsedMs();
    stage.Restart();
    const std::vector<int> query_words = options_.active_search.rounds > 0 && options_.active_search.words > 0
                                             ? retrieval_->NearestWords(features.descriptors, options_.active_search.words)
                                             : std::vector<int>();
    const double query_words_ms = stage.ElapsedMs();
    auto top = [&](int k) {
      return std::vector<RetrievalMatch>(ranked.begin(), ranked.begin() + std::min<size_t>(k, ranked.size()));
    };
    const RenderImage render = MakeRenderImage(image);
    LocalizationResult result =
        Attempt(features, query_float, query_words, *query_index, camera, top(options_.retrieval.top_k), render);
    // A query whose top-k images give too few consistent matches (a view the nearest
    // database images barely share: low retrieval scores among similar-looking
    // shop fronts) gets one more attempt over a wider shortlist; its stage times add
    // to the first attempt's.
    // Not after a refusal by the verification: a wider shortlist then brings more
    // places to choose from, not more evidence for this one (tiny seed 8: a correct
    // pose refused, then a wrong one registered from the top 20).
    if (!result.registered && !result.refused_pose_valid && options_.retrieval.fallback_top_k > options_.retrieval.top_k &&
        static_cast<int>(ranked.size()) > options_.retrieval.top_k) {
      LocalizationResult wider =
          Attempt(features, query_float, query_words, *query_index, camera, top(options_.retrieval.fallback_top_k), render);
      for (const auto& [name, ms] : result.timing_ms) wider.timing_ms[name] += ms;
      wider.fallback_reason = result.reason;
      result = std::move(wider);
    }
    result.timing_ms["retrieval"] = retrieval_ms;
    result.timing_ms["matching"] += query_index_ms;
    result.timing_ms["active_search"] += query_words_ms;
    result.timing_ms["total"] = total.ElapsedMs();
    return result;
  }

  LocalizationResult EmptyResult(const Features& features) const {
    LocalizationResult result;
    result.timing_ms = {{"features", 0.0}, {"retrieval", 0.0}, {"matching", 0.0},
                        {"ransac", 0.0}, {"refinement", 0.0}, {"active_search", 0.0}, {"total", 0.0}};
    result.num_features = static_cast<int>(features.keypoints.size());
    return result;
  }

  // Matching, pose and active search against the given retrieved images.
  LocalizationResult Attempt(const Features& features, const cv::Mat& query_float, const std::vector<int>& query_words,
                             const DescriptorIndex& query_index, const Camera& camera,
                             const std::vector<RetrievalMatch>& retrieved, const RenderImage& render) const {
    LocalizationResult result = EmptyResult(features);
    auto finish = [&](const std::string& reason) {
      result.registered = reason.empty();
      result.reason = reason;
      return result;
    };
    for (const RetrievalMatch& m : retrieved) {
      result.retrieved.push_back(map_->images[m.image_index].name);
      result.retrieval_scores.push_back(m.score);
    }
    Timer stage;

    // 2. Matching, lifted to 2D-3D, merged over the retrieved images. A 3D point
    // matched more than once keeps its closest descriptor.
    // The k images are matched in parallel; the merge then runs in retrieval order,
    // so the correspondences do not depend on which thread finished first.
    std::vector<std::vector<DescriptorMatch>> per_image(retrieved.size());
    auto match_image = [&](size_t r) {
      per_image[r] = MatchDescriptors(query_index, *database_[retrieved[r].image_index].index, options_.matching);
    };
    if (options_.parallel_matching) {
      tbb::parallel_for(size_t(0), retrieved.size(), match_image, tbb::simple_partitioner());
    } else {
      for (size_t r = 0; r < retrieved.size(); ++r) match_image(r);
    }
    struct Candidate {
      int keypoint;
      float distance;
    };
    std::unordered_map<int32_t, Candidate> by_point;
    std::vector<int32_t> point_order;  // first-seen order, for determinism
    for (size_t r = 0; r < retrieved.size(); ++r) {
      const DatabaseEntry& entry = database_[retrieved[r].image_index];
      const std::vector<DescriptorMatch>& matches = per_image[r];
      result.matches_per_image.push_back(static_cast<int>(matches.size()));
      for (const DescriptorMatch& dm : matches) {
        const int32_t point_id = entry.point_ids[dm.database_index];
        auto it = by_point.find(point_id);
        if (it == by_point.end()) {
          by_point.emplace(point_id, Candidate{dm.query_index, dm.distance});
          point_order.push_back(point_id);
        } else if (dm.distance < it->second.distance) {
          it->second = Candidate{dm.query_index, dm.distance};
        }
      }
    }
    std::vector<Eigen::Vector2d> pixels;
    std::vector<Eigen::Vector3d> points;
    pixels.reserve(point_order.size());
    points.reserve(point_order.size());
    for (int32_t id : point_order) {
      const cv::Point2f& pt = features.keypoints[by_point[id].keypoint].pt;
      pixels.emplace_back(pt.x, pt.y);
      points.push_back(map_->points[id].point_in_world.cast<double>());
    }
    result.num_matches = static_cast<int>(pixels.size());
    result.timing_ms["matching"] = stage.ElapsedMs();
    stage.Restart();
    if (result.num_matches < options_.min_inliers) {
      return finish(fmt::format("too few 2D-3D matches ({} < {})", result.num_matches, options_.min_inliers));
    }

    // 3. P3P LO-RANSAC.
    AbsolutePoseOptions pose_options = options_.pose;
    if (options_.active_search.rounds == 0) pose_options.ransac.max_alternatives = 0;
    const AbsolutePoseReport ransac =
        EstimateAbsolutePose(camera, pixels, points, WithIterationCap(pose_options, pixels.size()));
    result.ransac_trials = ransac.num_trials;
    result.num_inliers = ransac.num_inliers;
    result.inlier_ratio = result.num_matches > 0 ? double(ransac.num_inliers) / result.num_matches : 0.0;
    result.timing_ms["ransac"] = stage.ElapsedMs();
    stage.Restart();
    if (!ransac.success) return finish(ransac.reason);
    const int first_min_inliers = options_.active_search.rounds > 0
                                      ? std::min(options_.min_inliers, options_.min_tentative_inliers)
                                      : options_.min_inliers;
    if (ransac.num_inliers < first_min_inliers) {
      return finish(fmt::format("too few inliers ({} < {})", ransac.num_inliers, options_.min_inliers));
    }
    const bool tentative = ransac.num_inliers < options_.min_inliers;

    // 4. Ceres refinement over the inliers; inliers are re-collected once at the
    // refined pose (the refined pose usually explains a few more).
    Rigid3d pose = ransac.cam_from_world;
    std::vector<char> inliers = ransac.inlier_mask;
    PoseRefinementReport refined;
    std::string refine_failure;
    if (!Refine(camera, pixels, points, options_.pose.ransac.max_error, &pose, &inliers, &refined, &refine_failure)) {
      return finish(refine_failure);
    }
    result.timing_ms["refinement"] = stage.ElapsedMs();
    // An unstable refinement (few, clustered correspondences) gets a second chance:
    // active search from the RANSAC pose must then succeed for the query to register.
    const bool unstable = CenterErrorM(pose, ransac.cam_from_world) > options_.max_refinement_shift_m;
    if (unstable) {
      if (options_.active_search.rounds == 0) return finish("refinement moved the RANSAC pose too far (unstable)");
      pose = ransac.cam_from_world;
      inliers = ransac.inlier_mask;
    }

    // 5. Active search: re-match around the projections of nearby map points, then
    // re-estimate on the enlarged set. A round is kept only when it explains more
    // correspondences than the pose it started from.
    stage.Restart();
    // Compared at the active-search threshold so that rounds compete fairly.
    auto count_within = [&](const Rigid3d& p, const std::vector<Eigen::Vector2d>& px,
                            const std::vector<Eigen::Vector3d>& pts) {
      const double t2 = options_.active_search.ransac_px * options_.active_search.ransac_px;
      int n = 0;
      for (size_t i = 0; i < px.size(); ++i) n += SquaredReprojectionError(camera, p, px[i], pts[i]) <= t2;
      return n;
    };
    struct Hypothesis {
      Rigid3d pose;
      std::vector<Eigen::Vector2d> pixels;
      std::vector<Eigen::Vector3d> points;
      std::vector<char> inliers;
      PoseRefinementReport refined;
      int kept_inliers = 0;
      int rounds = 0;
      int matches = 0;
    };
    const double focal_px = 0.5 * (camera.FocalX() + camera.FocalY());
    const double initial_radius_px = focal_px * std::tan(options_.active_search.initial_radius_deg * M_PI / 180.0);
    const double final_radius_px = focal_px * std::tan(options_.active_search.radius_deg * M_PI / 180.0);
    auto run_active_search = [&](Hypothesis* h) {
      h->kept_inliers = count_within(h->pose, h->pixels, h->points);
      for (int round = 0; round < options_.active_search.rounds; ++round) {
        std::vector<Eigen::Vector2d> as_pixels;
        std::vector<Eigen::Vector3d> as_points;
        const double radius = std::max(final_radius_px, initial_radius_px / std::pow(2.0, round));
        ActiveSearch(features, query_float, query_words, camera, h->pose, retrieved, radius, &as_pixels, &as_points);
        h->matches = static_cast<int>(as_pixels.size());
        if (static_cast<int>(as_pixels.size()) < options_.min_inliers) break;
        AbsolutePoseOptions as_options = pose_options;
        as_options.ransac.max_error = options_.active_search.ransac_px;
        as_options.ransac.seed = options_.pose.ransac.seed + 7919ull * (round + 1);
        const AbsolutePoseReport as_ransac =
            EstimateAbsolutePose(camera, as_pixels, as_points, WithIterationCap(as_options, as_pixels.size()));
        if (!as_ransac.success) break;
        Rigid3d as_pose = as_ransac.cam_from_world;
        std::vector<char> as_inliers = as_ransac.inlier_mask;
        PoseRefinementReport as_refined;
        std::string why;
        if (!Refine(camera, as_pixels, as_points, options_.active_search.ransac_px, &as_pose, &as_inliers,
                    &as_refined, &why)) {
          break;
        }
        const int as_count = static_cast<int>(std::count(as_inliers.begin(), as_inliers.end(), 1));
        if (as_count <= h->kept_inliers || CenterErrorM(as_pose, h->pose) > options_.max_refinement_shift_m) break;
        h->pose = as_pose;
        h->pixels = std::move(as_pixels);
        h->points = std::move(as_points);
        h->inliers = std::move(as_inliers);
        h->refined = as_refined;
        h->kept_inliers = as_count;
        h->rounds = round + 1;
      }
    };
    const std::vector<Eigen::Vector2d> pixels_first = pixels;
    const std::vector<Eigen::Vector3d> points_first = points;
    Hypothesis primary{pose, pixels, points, inliers, refined};
    // Poses that active search started from or ended at: a further hypothesis that
    // refines to one of them would only repeat the search.
    std::vector<Rigid3d> searched;
    auto search_if_new = [&](Hypothesis* h) {
      for (const Rigid3d& p : searched) {
        if (RotationErrorDeg(p, h->pose) < pose_options.alternative_min_rotation_deg &&
            CenterErrorM(p, h->pose) < pose_options.alternative_min_center_distance_m) {
          return false;
        }
      }
      searched.push_back(h->pose);
      run_active_search(h);
      searched.push_back(h->pose);
      return true;
    };
    const bool search = options_.active_search.rounds > 0 &&
                        (options_.active_search.skip_inliers == 0 || ransac.num_inliers < options_.active_search.skip_inliers ||
                         unstable);
    if (search) {
      search_if_new(&primary);
      // A second hypothesis from the correspondences the first RANSAC model rejected:
      // with few, clustered matches a wrong model can win the first RANSAC, while the
      // right one then explains more of the re-matched points.
      std::vector<Eigen::Vector2d> rest_pixels;
      std::vector<Eigen::Vector3d> rest_points;
      for (size_t i = 0; i < ransac.inlier_mask.size(); ++i) {
        if (ransac.inlier_mask[i]) continue;
        rest_pixels.push_back(pixels_first[i]);
        rest_points.push_back(points_first[i]);
      }
      if (static_cast<int>(rest_pixels.size()) >= options_.min_inliers) {
        AbsolutePoseOptions rest_options = pose_options;
        rest_options.ransac.seed = options_.pose.ransac.seed + 104729ull;
        const AbsolutePoseReport rest =
            EstimateAbsolutePose(camera, rest_pixels, rest_points, WithIterationCap(rest_options, rest_pixels.size()));
        if (rest.success && rest.num_inliers >= options_.min_inliers) {
          Hypothesis second{rest.cam_from_world, rest_pixels, rest_points, rest.inlier_mask, {}};
          std::string why;
          if (Refine(camera, second.pixels, second.points, options_.pose.ransac.max_error, &second.pose,
                     &second.inliers, &second.refined, &why) &&
              CenterErrorM(second.pose, rest.cam_from_world) <= options_.max_refinement_shift_m) {
            if (search_if_new(&second) && second.rounds > 0 && second.kept_inliers > primary.kept_inliers) {
              primary = std::move(second);
            }
          }
        }
      }
      // The first RANSAC's runner-up poses (distinct hypotheses that explain a good
      // share of the same matches), each verified the same way.
      const int min_alternative_inliers = std::max(
          options_.min_inliers, static_cast<int>(std::ceil(options_.active_search.min_alternative_inlier_fraction * ransac.num_inliers)));
      for (size_t a = 0; a < ransac.alternatives.size(); ++a) {
        if (ransac.alternative_inliers[a] < min_alternative_inliers) continue;
        Hypothesis alternative{ransac.alternatives[a], pixels_first, points_first, {}, {}};
        alternative.inliers.resize(pixels_first.size());
        const double t2 = options_.pose.ransac.max_error * options_.pose.ransac.max_error;
        for (size_t i = 0; i < pixels_first.size(); ++i) {
          alternative.inliers[i] =
              SquaredReprojectionError(camera, alternative.pose, pixels_first[i], points_first[i]) <= t2;
        }
        std::string why;
        if (!Refine(camera, alternative.pixels, alternative.points, options_.pose.ransac.max_error, &alternative.pose,
                    &alternative.inliers, &alternative.refined, &why) ||
            CenterErrorM(alternative.pose, ransac.alternatives[a]) > options_.max_refinement_shift_m) {
          continue;
        }
        if (search_if_new(&alternative) && alternative.rounds > 0 && alternative.kept_inliers > primary.kept_inliers) {
          primary = std::move(alternative);
        }
      }
    }
    // The best distinct minimum elsewhere on the first correspondences, searched
    // like the pose: its re-matched points against the pose's decide the
    // verification's competitor (b). It never replaces the pose: a rival that
    // re-matches more is no better evidence for itself than for the pose (on
    // `small`, taking it registered two poses 1.4 m off that were otherwise refused).
    Rival rival;
    if (options_.active_search.rounds > 0 && options_.verification.find_rival) {
      std::optional<Rigid3d> other = FindRival(camera, pixels_first, points_first, primary.pose, pose_options);
      if (other) {
        const double t2 = options_.pose.ransac.max_error * options_.pose.ransac.max_error;
        auto first_inliers = [&](const Rigid3d& p) {
          std::vector<char> mask(pixels_first.size());
          for (size_t i = 0; i < pixels_first.size(); ++i) {
            mask[i] = SquaredReprojectionError(camera, p, pixels_first[i], points_first[i]) <= t2;
          }
          return mask;
        };
        // A pose whose search was skipped (many first inliers) is searched here, on
        // a copy, so that both counts are of re-matched points.
        Hypothesis own = primary;
        if (!search) run_active_search(&own);
        Hypothesis challenger{*other, pixels_first, points_first, first_inliers(*other), {}};
        run_active_search(&challenger);
        const PoseVerificationOptions& vo = options_.verification;
        if (CenterErrorM(challenger.pose, own.pose) > vo.competitor_min_distance_m ||
            RotationErrorDeg(challenger.pose, own.pose) > vo.competitor_min_rotation_deg) {
          rival = Rival{true, challenger.pose, challenger.kept_inliers, own.kept_inliers};
        }
      }
    }
    pose = primary.pose;
    pixels = std::move(primary.pixels);
    points = std::move(primary.points);
    inliers = std::move(primary.inliers);
    refined = primary.refined;
    result.num_matches = static_cast<int>(pixels.size());
    result.active_search_rounds = primary.rounds;
    result.active_search_matches = primary.matches;
    result.timing_ms["active_search"] = stage.ElapsedMs();
    if (unstable && result.active_search_rounds == 0) {
      return finish("refinement moved the RANSAC pose too far (unstable)");
    }
    if (tentative && result.active_search_rounds == 0) {
      return finish(fmt::format("too few inliers ({} < {}; active search found no more)", ransac.num_inliers,
                                options_.min_inliers));
    }
    // The covariance once, at the chosen pose over its inliers (the refinements
    // of the hypotheses skip it).
    if (options_.refinement.compute_covariance) {
      stage.Restart();
      std::vector<Eigen::Vector2d> inlier_pixels;
      std::vector<Eigen::Vector3d> inlier_points;
      for (size_t i = 0; i < pixels.size(); ++i) {
        if (!inliers[i]) continue;
        inlier_pixels.push_back(pixels[i]);
        inlier_points.push_back(points[i]);
      }
      const PoseRefinementReport final_refinement =
          RefineAbsolutePose(camera, inlier_pixels, inlier_points, pose, options_.refinement);
      if (final_refinement.success) {
        pose = final_refinement.cam_from_world;
        refined = final_refinement;
      }
      result.timing_ms["refinement"] += stage.ElapsedMs();
    }
    int count = 0;
    double error_sum = 0.0;
    for (size_t i = 0; i < pixels.size(); ++i) {
      if (!inliers[i]) continue;
      ++count;
      error_sum += std::sqrt(SquaredReprojectionError(camera, pose, pixels[i], points[i]));
    }
    result.num_inliers = count;
    result.inlier_ratio = double(count) / result.num_matches;
    result.reprojection_error_px = count > 0 ? error_sum / count : 0.0;
    result.covariance = refined.covariance;
    result.cam_from_world = pose;
    if (count < options_.min_inliers) {
      return finish(fmt::format("too few inliers after refinement ({} < {})", count, options_.min_inliers));
    }
    if (result.inlier_ratio < options_.min_inlier_ratio) {
      return finish(fmt::format("inlier ratio {:.3f} below {:.3f}", result.inlier_ratio,
                                options_.min_inlier_ratio));
    }
    // 6. Verification: is this the place, and is the pose determined?
    stage.Restart();
    std::vector<char> final_inliers(pixels.size());
    for (size_t i = 0; i < pixels.size(); ++i) {
      final_inliers[i] = SquaredReprojectionError(camera, pose, pixels[i], points[i]) <=
                         options_.pose.ransac.max_error * options_.pose.ransac.max_error;
    }
    result.verification = Verify(features, camera, pose, pixels, final_inliers, pixels_first, points_first,
                                 pose_options, rival, result, render);
    result.confidence = result.verification.confidence;
    result.timing_ms["verification"] = stage.ElapsedMs();
    if (result.confidence < options_.verification.min_confidence) {
      result.refused_pose_valid = true;
      result.refused_pose = pose;
      return finish(fmt::format("low confidence {:.2f} (< {:.2f}): {}", result.confidence,
                                options_.verification.min_confidence, result.verification.Describe()));
    }
    return finish("");
  }

  // Robust standardisation: (v - median) / (1.4826 MAD), MAD floored at 1 grey level.
  static void Standardise(std::vector<double>* v) {
    std::vector<double> sorted = *v;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double median = sorted[sorted.size() / 2];
    for (double& x : sorted) x = std::abs(x - median);
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double scale = 1.4826 * std::max(1.0, sorted[sorted.size() / 2]);
    for (double& x : *v) x = (x - median) / scale;
  }

  // A pose that competes with the chosen one (PoseVerification's competitor (b)).
  struct Rival {
    bool found = false;
    Rigid3d pose;
    int inliers = 0;       // its inliers on its own correspondences after active search
    int pose_inliers = 0;  // the chosen pose's, counted the same way
  };

  // The best pose beyond the verification's competitor distance or rotation from
  // `pose` on these correspondences (RANSAC with `pose`'s surroundings excluded),
  // kept only when it explains at least half as many of them as `pose` (less could
  // not refuse it at the default scoring) and its refinement stays out there: one
  // that slides back is `pose` seen from the slope of its own minimum. Another
  // minimum that explains the same correspondences is what a far wall with few
  // near points gives, where a rotation trades for a translation.
  std::optional<Rigid3d> FindRival(const Camera& camera, const std::vector<Eigen::Vector2d>& pixels,
                                   const std::vector<Eigen::Vector3d>& points, const Rigid3d& pose,
                                   const AbsolutePoseOptions& pose_options) const {
    const PoseVerificationOptions& o = options_.verification;
    const double t2 = options_.pose.ransac.max_error * options_.pose.ransac.max_error;
    int own = 0;
    for (size_t i = 0; i < pixels.size(); ++i) own += SquaredReprojectionError(camera, pose, pixels[i], points[i]) <= t2;
    const int weakest = std::max(o.competitor_min_inliers, own / 2);
    if (static_cast<int>(pixels.size()) < weakest) return std::nullopt;
    AbsolutePoseOptions elsewhere = pose_options;
    elsewhere.ransac.seed = options_.pose.ransac.seed + 32452843ull;
    elsewhere.ransac.max_alternatives = 0;
    const double share = std::min(1.0, static_cast<double>(weakest) / pixels.size());
    elsewhere.ransac.max_iterations =
        RequiredIterations(share, 3, options_.pose.ransac.confidence, options_.pose.ransac.max_iterations);
    elsewhere.ransac.min_iterations = std::min(50, elsewhere.ransac.max_iterations);
    elsewhere.excluded_pose = pose;
    elsewhere.exclusion_center_distance_m = o.competitor_min_distance_m;
    elsewhere.exclusion_rotation_deg = o.competitor_min_rotation_deg;
    const AbsolutePoseReport other = EstimateAbsolutePose(camera, pixels, points, elsewhere);
    if (!other.success || other.num_inliers < weakest) return std::nullopt;
    Rigid3d rival = other.cam_from_world;
    std::vector<char> inliers = other.inlier_mask;
    PoseRefinementReport refined;
    std::string why;
    if (!Refine(camera, pixels, points, options_.pose.ransac.max_error, &rival, &inliers, &refined, &why)) return std::nullopt;
    if (CenterErrorM(rival, pose) <= o.competitor_min_distance_m && RotationErrorDeg(rival, pose) <= o.competitor_min_rotation_deg) {
      return std::nullopt;
    }
    if (std::count(inliers.begin(), inliers.end(), 1) < weakest) return std::nullopt;
    return rival;
  }

  // The checks of PoseVerificationOptions on a pose that passed the inlier tests.
  // `pixels` / `inliers`: the pose's final correspondences; `pixels_first` /
  // `points_first`: the merged image-to-image correspondences (every retrieved
  // place's), on which the pose and its competitor are compared.
  PoseVerification Verify(const Features& features, const Camera& camera, const Rigid3d& pose,
                          const std::vector<Eigen::Vector2d>& pixels, const std::vector<char>& inliers,
                          const std::vector<Eigen::Vector2d>& pixels_first,
                          const std::vector<Eigen::Vector3d>& points_first, const AbsolutePoseOptions& pose_options,
                          const Rival& rival, const LocalizationResult& result, const RenderImage& render) const {
    const PoseVerificationOptions& o = options_.verification;
    PoseVerification v;
    v.checked = true;
    auto clamp01 = [](double x) { return std::clamp(x, 0.0, 1.0); };
    v.inlier_score = clamp01(static_cast<double>(result.num_inliers) / o.good_inliers);
    // Spread over the cells that hold query keypoints (a plain wall gives none:
    // inliers cannot be where the image has no features).
    {
      const int cells = o.grid_cols * o.grid_rows;
      std::vector<char> has_keypoint(cells, 0), has_inlier(cells, 0);
      auto cell = [&](double x, double y) {
        const int cx = std::clamp(static_cast<int>((x + 0.5) * o.grid_cols / camera.width), 0, o.grid_cols - 1);
        const int cy = std::clamp(static_cast<int>((y + 0.5) * o.grid_rows / camera.height), 0, o.grid_rows - 1);
        return cy * o.grid_cols + cx;
      };
      for (const cv::KeyPoint& kp : features.keypoints) has_keypoint[cell(kp.pt.x, kp.pt.y)] = 1;
      for (size_t i = 0; i < pixels.size(); ++i) {
        if (inliers[i]) has_inlier[cell(pixels[i].x(), pixels[i].y())] = 1;
      }
      const int with_keypoints = static_cast<int>(std::count(has_keypoint.begin(), has_keypoint.end(), 1));
      const int with_inliers = static_cast<int>(std::count(has_inlier.begin(), has_inlier.end(), 1));
      v.spread = with_keypoints > 0 ? static_cast<double>(with_inliers) / with_keypoints : 0.0;
      v.spread_score = clamp01(v.spread / o.good_spread);
    }
    // Competitor: the best pose elsewhere (beyond competitor_min_distance_m or
    // competitor_min_rotation_deg), from two searches on the merged correspondences:
    // (a) RANSAC on those this pose does not explain: a repeated place (another
    // shop front's points); (b) `rival` (FindRival, verified by active search like
    // the pose: its re-matched inliers against the pose's).
    {
      const double t2 = options_.pose.ransac.max_error * options_.pose.ransac.max_error;
      std::vector<Eigen::Vector2d> rest_pixels;
      std::vector<Eigen::Vector3d> rest_points;
      for (size_t i = 0; i < pixels_first.size(); ++i) {
        if (SquaredReprojectionError(camera, pose, pixels_first[i], points_first[i]) <= t2) {
          ++v.pose_inliers_first;
        } else {
          rest_pixels.push_back(pixels_first[i]);
          rest_points.push_back(points_first[i]);
        }
      }
      v.competitor_score = 1.0;
      // `own`: the pose's inliers on the correspondences the rival was found on.
      auto consider = [&](const Rigid3d& rival, int rival_inliers, int own, double score, const char* kind) {
        const double distance = CenterErrorM(rival, pose);
        const double rotation = RotationErrorDeg(rival, pose);
        if (rival_inliers < o.competitor_min_inliers) return;
        if (distance <= o.competitor_min_distance_m && rotation <= o.competitor_min_rotation_deg) return;
        if (score >= v.competitor_score && v.competitor_inliers > 0) return;
        v.competitor_inliers = rival_inliers;
        v.competitor_pose_inliers = own;
        v.competitor_distance_m = distance;
        v.competitor_rotation_deg = rotation;
        v.competitor_score = score;
        v.competitor_kind = kind;
      };
      if (static_cast<int>(rest_pixels.size()) >= o.competitor_min_inliers) {
        AbsolutePoseOptions rest_options = pose_options;
        rest_options.ransac.seed = options_.pose.ransac.seed + 15485863ull;
        rest_options.ransac.max_alternatives = 0;
        const double weakest = std::min(1.0, static_cast<double>(o.competitor_min_inliers) / rest_pixels.size());
        rest_options.ransac.max_iterations =
            RequiredIterations(weakest, 3, options_.pose.ransac.confidence, options_.pose.ransac.max_iterations);
        rest_options.ransac.min_iterations = std::min(50, rest_options.ransac.max_iterations);
        const AbsolutePoseReport rest = EstimateAbsolutePose(camera, rest_pixels, rest_points, rest_options);
        if (rest.success) {
          const double ratio = static_cast<double>(rest.num_inliers) / std::max(1, v.pose_inliers_first);
          consider(rest.cam_from_world, rest.num_inliers, v.pose_inliers_first,
                   clamp01((1.0 - ratio) / (1.0 - o.full_score_competitor_ratio)), "elsewhere");
        }
      }
      if (rival.found) {
        // Both counts are of re-matched points, each around its own pose: their
        // difference in Poisson standard deviations.
        const double margin = (rival.pose_inliers - rival.inliers) / std::sqrt(std::max(1, rival.pose_inliers + rival.inliers));
        consider(rival.pose, rival.inliers, rival.pose_inliers, clamp01(margin / o.rival_good_margin_sigma), "rival");
      }
    }
    // Render check: the map's grey levels at the pose against the image's.
    if (!render.grey.empty()) {
      const Eigen::Vector3d center = CameraCenterInWorld(pose);
      const Eigen::Vector3d axis = pose.rotation.conjugate() * Eigen::Vector3d::UnitZ();
      const double min_cos = std::cos(o.render_max_angle_deg * M_PI / 180.0);
      std::vector<std::pair<double, size_t>> near;
      for (size_t i = 0; i < map_->images.size(); ++i) {
        const double d = (image_centers_[i] - center).norm();
        if (d > o.render_max_distance_m) continue;
        const Eigen::Vector3d other_axis = map_->images[i].cam_from_world.rotation.conjugate() * Eigen::Vector3d::UnitZ();
        if (axis.dot(other_axis) < min_cos) continue;
        near.emplace_back(d, i);
      }
      std::sort(near.begin(), near.end());
      if (static_cast<int>(near.size()) > o.render_images) near.resize(o.render_images);
      std::vector<char> seen(map_->points.size(), 0);
      std::vector<double> map_grey, image_grey;
      for (const auto& [d, i] : near) {
        for (const int32_t id : database_[i].point_ids) {
          if (seen[id]) continue;
          seen[id] = 1;
          const MapPoint& p = map_->points[id];
          const Eigen::Vector3d point_in_cam = pose * p.point_in_world.cast<double>();
          if (point_in_cam.z() < 0.05) continue;
          const Eigen::Vector2d uv = camera.ImgFromCam(point_in_cam);
          const int x = static_cast<int>(std::lround(uv.x())), y = static_cast<int>(std::lround(uv.y()));
          if (x < 0 || y < 0 || x >= render.grey.cols || y >= render.grey.rows) continue;
          map_grey.push_back(0.299 * p.color[0] + 0.587 * p.color[1] + 0.114 * p.color[2]);
          image_grey.push_back(render.grey.at<uint8_t>(y, x));
        }
      }
      v.render_points = static_cast<int>(map_grey.size());
      // A map without colours (all one grey: bundles assembled in code) cannot be
      // compared.
      const bool coloured = std::any_of(map_grey.begin(), map_grey.end(),
                                        [&](double g) { return std::abs(g - map_grey.front()) > 1.0; });
      if (v.render_points >= o.render_min_points && coloured) {
        Standardise(&map_grey);
        Standardise(&image_grey);
        int agree = 0;
        for (size_t k = 0; k < map_grey.size(); ++k) agree += std::abs(map_grey[k] - image_grey[k]) <= o.render_tolerance_sd;
        v.render_agreement = static_cast<double>(agree) / v.render_points;
        v.render_score = clamp01((v.render_agreement - o.render_chance) / (o.render_good - o.render_chance));
      }
    }
    // Covariance: the camera centre's 1-sigma.
    {
      const double sigma_m = std::sqrt(std::max(0.0, result.covariance.bottomRightCorner<3, 3>().trace()));
      v.covariance_score = options_.refinement.compute_covariance
                               ? clamp01((o.bad_sigma_m - sigma_m) / (o.bad_sigma_m - o.good_sigma_m))
                               : -1.0;
    }
    v.confidence = 1.0;
    v.weakest = "none";
    for (const auto& [name, score] : {std::pair<const char*, double>{"inliers", v.inlier_score},
                                      {"spread", v.spread_score},
                                      {"competitor", v.competitor_score},
                                      {"render", o.render_in_confidence ? v.render_score : -1.0},
                                      {"covariance", v.covariance_score}}) {
      if (score >= 0 && score < v.confidence) {
        v.confidence = score;
        v.weakest = name;
      }
    }
    return v;
  }

  // RANSAC needs no more samples than it takes to draw, with the target confidence,
  // one all-inlier sample of the weakest model that would still be accepted
  // (min_inliers of n correspondences): a model with fewer inliers is rejected
  // anyway. Without this cap a hopeless set (the outliers of the first model, a few
  // dozen points) ran all ransac_max_iterations samples, ~40 % of a query's time.
  AbsolutePoseOptions WithIterationCap(AbsolutePoseOptions pose_options, size_t n) const {
    const double weakest = std::min(1.0, static_cast<double>(options_.min_inliers) / std::max<size_t>(1, n));
    pose_options.ransac.max_iterations =
        RequiredIterations(weakest, 3, options_.pose.ransac.confidence, options_.pose.ransac.max_iterations);
    pose_options.ransac.min_iterations = std::min(50, pose_options.ransac.max_iterations);
    return pose_options;
  }

  // Two Ceres passes over the inliers (re-collected at `threshold_px` after each).
  // No covariance (computed once for the chosen pose).
  bool Refine(const Camera& camera, const std::vector<Eigen::Vector2d>& pixels,
              const std::vector<Eigen::Vector3d>& points, double threshold_px, Rigid3d* pose,
              std::vector<char>* inliers, PoseRefinementReport* refined, std::string* why) const {
    const double t2 = threshold_px * threshold_px;
    for (int pass = 0; pass < 2; ++pass) {
      std::vector<Eigen::Vector2d> inlier_pixels;
      std::vector<Eigen::Vector3d> inlier_points;
      for (size_t i = 0; i < inliers->size(); ++i) {
        if ((*inliers)[i]) {
          inlier_pixels.push_back(pixels[i]);
          inlier_points.push_back(points[i]);
        }
      }
      PoseRefinementOptions refinement = options_.refinement;
      refinement.compute_covariance = false;
      *refined = RefineAbsolutePose(camera, inlier_pixels, inlier_points, *pose, refinement);
      if (!refined->success) {
        *why = refined->reason;
        return false;
      }
      *pose = refined->cam_from_world;
      for (size_t i = 0; i < pixels.size(); ++i) {
        (*inliers)[i] = SquaredReprojectionError(camera, *pose, pixels[i], points[i]) <= t2;
      }
    }
    return true;
  }

  // Pose-guided 2D-3D matching (Sattler et al., "Efficient & Effective Prioritized
  // Matching for Large-Scale Image-Based Localization", TPAMI 2017, active search):
  // the points seen by the retrieved images and by database images near `pose` are
  // projected into the query; a keypoint is compared only with points projected
  // within the radius, each point by its closest observation descriptor, and kept
  // when the best point passes the ratio test against the second best.
  void ActiveSearch(const Features& features, const cv::Mat& query_float, const std::vector<int>& query_words,
                    const Camera& camera,
                    const Rigid3d& pose, const std::vector<RetrievalMatch>& retrieved, double radius,
                    std::vector<Eigen::Vector2d>* out_pixels, std::vector<Eigen::Vector3d>* out_points) const {
    // Candidates: the points of the retrieved images and of every database image
    // within active_search_max_distance_m, through all their observations.
    // Selecting images by a 5 m distance and a 60 deg optical-axis limit (or, per
    // observation, by a 60-90 deg view-angle limit) missed much of what a query sees
    // from off the mapping path; the matches of a small, far patch then fitted a
    // pose 0.2-5 m off (docs/localize.md).
    const Eigen::Vector3d center = CameraCenterInWorld(pose);
    std::vector<char> selected(map_->images.size(), 0);
    for (const RetrievalMatch& m : retrieved) selected[m.image_index] = 1;
    for (size_t i = 0; i < map_->images.size(); ++i) {
      if ((image_centers_[i] - center).norm() <= options_.active_search.max_distance_m) selected[i] = 1;
    }
    // Normalised-coordinate box of the image (its border unprojected, with a margin
    // for distortion): points outside it skip the (distorted) projection.
    double min_x = std::numeric_limits<double>::infinity(), max_x = -min_x, min_y = min_x, max_y = -min_x;
    for (int e = 0; e <= 8; ++e) {
      const double u = (camera.width - 1.0) * e / 8.0, v = (camera.height - 1.0) * e / 8.0;
      for (const Eigen::Vector2d& border : {Eigen::Vector2d(u, -0.5), Eigen::Vector2d(u, camera.height - 0.5),
                                            Eigen::Vector2d(-0.5, v), Eigen::Vector2d(camera.width - 0.5, v)}) {
        const Eigen::Vector3d n = camera.CamFromImg(border);
        min_x = std::min(min_x, n.x());
        max_x = std::max(max_x, n.x());
        min_y = std::min(min_y, n.y());
        max_y = std::max(max_y, n.y());
      }
    }
    const double margin_x = 0.2 * (max_x - min_x), margin_y = 0.2 * (max_y - min_y);
    min_x -= margin_x;
    max_x += margin_x;
    min_y -= margin_y;
    max_y += margin_y;
    // Observations (image, indexed row) of the points that project into the image,
    // in image order for determinism; each point projected once.
    constexpr int kUnseen = -1, kOutside = -2;
    std::vector<int> slot_of_point(map_->points.size(), kUnseen);
    std::vector<int32_t> slot_point;
    std::vector<Eigen::Vector2d> projected;
    std::vector<std::vector<std::pair<int, int>>> slot_observations;
    for (size_t i = 0; i < map_->images.size(); ++i) {
      if (!selected[i]) continue;
      const DatabaseEntry& entry = database_[i];
      for (size_t k = 0; k < entry.point_ids.size(); ++k) {
        const int32_t id = entry.point_ids[k];
        int& slot = slot_of_point[id];
        if (slot == kOutside) continue;
        if (slot == kUnseen) {
          const Eigen::Vector3d point_in_cam = pose * map_->points[id].point_in_world.cast<double>();
          const double z = point_in_cam.z();
          if (z < 1e-3 || point_in_cam.x() < min_x * z || point_in_cam.x() > max_x * z ||
              point_in_cam.y() < min_y * z || point_in_cam.y() > max_y * z) {
            slot = kOutside;
            continue;
          }
          const Eigen::Vector2d uv = camera.ImgFromCam(point_in_cam);
          if (!(uv.x() >= -0.5 && uv.y() >= -0.5 && uv.x() < camera.width - 0.5 && uv.y() < camera.height - 0.5)) {
            slot = kOutside;
            continue;
          }
          slot = static_cast<int>(slot_point.size());
          slot_point.push_back(id);
          projected.push_back(uv);
          slot_observations.emplace_back();
        }
        slot_observations[slot].emplace_back(static_cast<int>(i), static_cast<int>(k));
      }
    }
    // A grid of radius-sized cells over the projections.
    const int cols = std::max(1, static_cast<int>(std::ceil(camera.width / radius)));
    const int rows = std::max(1, static_cast<int>(std::ceil(camera.height / radius)));
    std::vector<std::vector<int>> grid(static_cast<size_t>(cols) * rows);
    for (size_t s = 0; s < slot_point.size(); ++s) {
      const Eigen::Vector2d& uv = projected[s];
      const int cx = std::clamp(static_cast<int>((uv.x() + 0.5) / radius), 0, cols - 1);
      const int cy = std::clamp(static_cast<int>((uv.y() + 0.5) / radius), 0, rows - 1);
      grid[static_cast<size_t>(cy) * cols + cx].push_back(static_cast<int>(s));
    }
    const double r2 = radius * radius;
    const float ratio2 = static_cast<float>(options_.active_search.ratio * options_.active_search.ratio);
    const float max_d2 = static_cast<float>(options_.active_search.max_descriptor_distance *
                                            options_.active_search.max_descriptor_distance);
    struct Best {
      int keypoint = -1;
      float d2 = 0.f;
    };
    std::vector<Best> best_for_slot(slot_point.size());
    // A keypoint meets only the observations whose visual word is among its nearest
    // (Sattler et al.'s vocabulary-based search): a true match shares one almost
    // always, and ~1 % of the pairs within the radius remain to compare.
    const int words_per_keypoint =
        features.keypoints.empty() ? 0 : static_cast<int>(query_words.size() / features.keypoints.size());
    // Each keypoint's nearest and second-nearest projected point, found for all
    // keypoints at once; merged into best_for_slot in keypoint order below, so the
    // result is that of one thread.
    const int num_keypoints = static_cast<int>(features.keypoints.size());
    std::vector<int> nearest(num_keypoints, -1);
    std::vector<float> nearest_d2(num_keypoints), second_nearest_d2(num_keypoints);
    auto search_keypoint = [&](int q) {
      const cv::Point2f& pt = features.keypoints[q].pt;
      const int cx = static_cast<int>((pt.x + 0.5) / radius);
      const int cy = static_cast<int>((pt.y + 0.5) / radius);
      const Descriptor128 fq(query_float.ptr<float>(q));
      int best = -1;
      float best_d2 = std::numeric_limits<float>::infinity();
      float second_d2 = std::numeric_limits<float>::infinity();
      for (int gy = std::max(0, cy - 1); gy <= std::min(rows - 1, cy + 1); ++gy) {
        for (int gx = std::max(0, cx - 1); gx <= std::min(cols - 1, cx + 1); ++gx) {
          for (int s : grid[static_cast<size_t>(gy) * cols + gx]) {
            if ((projected[s] - Eigen::Vector2d(pt.x, pt.y)).squaredNorm() > r2) continue;
            float d2 = std::numeric_limits<float>::infinity();
            for (const auto& [image, row] : slot_observations[s]) {
              if (words_per_keypoint > 0) {
                const int word = database_[image].words[row];
                const int* own = query_words.data() + static_cast<size_t>(q) * words_per_keypoint;
                if (std::find(own, own + words_per_keypoint, word) == own + words_per_keypoint) continue;
              }
              const Descriptor128 fd(database_[image].index->descriptors().ptr<float>(row));
              d2 = std::min(d2, (fq - fd).squaredNorm());
            }
            if (d2 < best_d2) {
              second_d2 = best_d2;
              best_d2 = d2;
              best = s;
            } else if (d2 < second_d2) {
              second_d2 = d2;
            }
          }
        }
      }
      nearest[q] = best;
      nearest_d2[q] = best_d2;
      second_nearest_d2[q] = second_d2;
    };
    if (options_.parallel_matching) {
      tbb::parallel_for(tbb::blocked_range<int>(0, num_keypoints, 64), [&](const tbb::blocked_range<int>& range) {
        for (int q = range.begin(); q < range.end(); ++q) search_keypoint(q);
      });
    } else {
      for (int q = 0; q < num_keypoints; ++q) search_keypoint(q);
    }
    for (int q = 0; q < num_keypoints; ++q) {
      const int best = nearest[q];
      const float best_d2 = nearest_d2[q], second_d2 = second_nearest_d2[q];
      if (best < 0 || best_d2 > max_d2) continue;
      if (std::isfinite(second_d2) && best_d2 >= ratio2 * second_d2) continue;
      Best& b = best_for_slot[best];
      if (b.keypoint < 0 || best_d2 < b.d2) b = Best{q, best_d2};
    }
    for (size_t s = 0; s < slot_point.size(); ++s) {
      if (best_for_slot[s].keypoint < 0) continue;
      const cv::Point2f& pt = features.keypoints[best_for_slot[s].keypoint].pt;
      out_pixels->emplace_back(pt.x, pt.y);
      out_points->push_back(map_->points[slot_point[s]].point_in_world.cast<double>());
    }
  }

  std::shared_ptr<const MapBundle> map_;
  LocalizerOptions options_;
  std::unique_ptr<RetrievalIndex> retrieval_;
  std::vector<DatabaseEntry> database_;
  std::vector<Eigen::Vector3d> image_centers_;     // database camera centres (world)
};

}  // namespace

std::unique_ptr<Localizer> Localizer::Create(std::shared_ptr<const MapBundle> map,
                                             const LocalizerOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("localizer options: " + why);
  if (!map) throw InputError("localizer: no map bundle given");
  if (map->images.empty()) throw InputError("images.bin", 0, "map bundle has no database images");
  LocalizerOptions used = options;
  if (options.features_from_map) RecordedFeatureOptions(*map, &used.features);
  return std::make_unique<LocalizerImpl>(std::move(map), used);
}

}  // namespace dnd
