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
#include "localize/active_search.h"
#include "localize/internal/gather_correspondences.h"
#include "localize/internal/hypotheses.h"
#include "localize/internal/pose_steps.h"
#include "localize/internal/rival.h"
#include "localize/internal/verify_pose.h"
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
  if (!(competitor_max_database_distance_m > 0)) return fail("competitor_max_database_distance_m must be > 0");
  if (!(rival_good_margin_sigma > 0)) return fail("rival_good_margin_sigma must be > 0");
  if (rival_strong_inliers < 0) return fail("rival_strong_inliers must be >= 0");
  if (!(rival_slide_m >= 0)) return fail("rival_slide_m must be >= 0");
  if (!(rival_strong_spread >= 0 && rival_strong_spread <= 1)) return fail("rival_strong_spread must be in [0, 1]");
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
    return fmt::format("ambiguous: another place {:.2f} m / {:.1f} deg away, from the matches this pose does not "
                       "explain, re-matches {} points against this pose's {}",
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
  if (elsewhere_score >= 0) j["elsewhere_score"] = elsewhere_score;
  if (rival_score >= 0) {
    j["rival"] = {{"score", rival_score},
                  {"inliers", rival_inliers},
                  {"pose_inliers", rival_pose_inliers},
                  {"distance_m", rival_distance_m},
                  {"rotation_deg", rival_rotation_deg}};
  }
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
  if (retry_min_inliers < 4) return fail("retry_min_inliers must be >= 4");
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
  j["query_first_octave"] = query_first_octave;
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

// The grey query image for the render check, smoothed over 3x3 pixels (a map
// point's colour is its keypoint's pixel in a database image; the projection
// lands within a pixel or two of it). Empty: no render check.
cv::Mat RenderGrey(const cv::Mat* image) {
  if (!image || image->empty()) return cv::Mat();
  cv::Mat grey, smoothed;
  if (image->channels() == 3) cv::cvtColor(*image, grey, cv::COLOR_BGR2GRAY);
  else if (image->channels() == 4) cv::cvtColor(*image, grey, cv::COLOR_BGRA2GRAY);
  else grey = *image;
  cv::blur(grey, smoothed, cv::Size(3, 3));
  return smoothed;
}

// What every attempt of one query shares.
struct QueryContext {
  const Features* features = nullptr;
  cv::Mat descriptors;             // unit float RootSIFT
  // Nearest visual words per keypoint, for active search: computed on its first
  // search (WordsForSearch), since most queries with many inliers never search
  // and the words cost a product with the whole vocabulary.
  mutable std::optional<std::vector<int>> words;
  std::unique_ptr<DescriptorIndex> index;  // for the mutual check
  const Camera* camera = nullptr;
  cv::Mat render_grey;
};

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
      DatabaseImageIndex& entry = database_[i];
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
    active_search_ =
        std::make_unique<ActiveSearch>(*map_, database_, options_.active_search, options_.parallel_matching);
  }

  LocalizationResult Localize(const cv::Mat& image, const Camera& camera) const override {
    if (image.empty()) throw InputError("query image is empty or could not be decoded");
    if (image.cols != camera.width || image.rows != camera.height) {
      throw InputError(fmt::format("query image is {}x{} but its camera is {}x{}", image.cols,
                                   image.rows, camera.width, camera.height));
    }
    if (image.depth() != CV_8U) throw InputError("query image must be 8-bit");
    Timer timer;
    FeatureReport extracted;
    const Features features = ExtractRootSift(image, options_.features, cv::Mat(), &extracted);
    const double features_ms = timer.ElapsedMs();
    LocalizationResult result = LocalizeWith(features, camera, &image);
    result.query_first_octave = extracted.first_octave;
    result.timing_ms["features"] = features_ms;
    result.timing_ms["total"] += features_ms;
    if (result.registered || result.refused_pose_valid || !options_.doubled_octave_retry ||
        result.query_first_octave != 0) {
      return result;
    }
    FeatureOptions doubled = options_.features;
    doubled.first_octave = -1;
    timer.Restart();
    const Features finer = ExtractRootSift(image, doubled);
    const double finer_ms = timer.ElapsedMs();
    LocalizationResult retry = LocalizeWith(finer, camera, &image, /*widen=*/false);
    retry.timing_ms["features"] = finer_ms;
    retry.timing_ms["total"] += finer_ms;
    const int needed = std::max(options_.min_inliers, options_.retry_min_inliers);
    if (retry.registered && retry.num_inliers >= needed) {
      retry.fallback_reason = "octave 0: " + result.reason;
      retry.query_first_octave = -1;
      for (const auto& [name, ms] : result.timing_ms) retry.timing_ms[name] += ms;
      return retry;
    }
    result.reason += "; doubled octave: " + (retry.registered ? fmt::format("{} inliers (< {})", retry.num_inliers, needed)
                                                              : retry.reason);
    for (const auto& [name, ms] : retry.timing_ms) result.timing_ms[name] += ms;
    return result;
  }

  LocalizationResult LocalizeFeatures(const Features& features, const Camera& camera) const override {
    return LocalizeWith(features, camera, nullptr);
  }

 private:
  // `image` (may be null) is the query image, for the render check; `widen`: the
  // fallback_top_k attempt after a failed top_k one.
  LocalizationResult LocalizeWith(const Features& features, const Camera& camera, const cv::Mat* image,
                                  bool widen = true) const {
    camera.Validate("query camera");
    Timer total;
    if (features.keypoints.size() < 4) {
      LocalizationResult result = EmptyResult(features);
      result.reason = "too few features in the query image";
      result.timing_ms["total"] = total.ElapsedMs();
      return result;
    }
    const ShortlistOptions& shortlist = options_.retrieval;
    // 1. Retrieval, ranked as far as the fallback may need.
    Timer stage;
    const std::vector<RetrievalMatch> ranked =
        retrieval_->Query(features.descriptors, std::max(shortlist.top_k, shortlist.fallback_top_k));
    const double retrieval_ms = stage.ElapsedMs();
    stage.Restart();
    QueryContext query;
    query.features = &features;
    query.camera = &camera;
    query.descriptors = features.DescriptorsFloat();
    query.index = DescriptorIndex::ForQuery(query.descriptors, options_.matching);
    const double query_index_ms = stage.ElapsedMs();
    auto top = [&](int k) {
      return std::vector<RetrievalMatch>(ranked.begin(), ranked.begin() + std::min<size_t>(k, ranked.size()));
    };
    query.render_grey = RenderGrey(image);
    LocalizationResult result = Attempt(query, top(shortlist.top_k));
    // A query whose top-k images give too few consistent matches (a view the nearest
    // database images barely share: low retrieval scores among similar-looking
    // shop fronts) gets one more attempt over a wider shortlist; its stage times add
    // to the first attempt's.
    // Not after a refusal by the verification: a wider shortlist then brings more
    // places to choose from, not more evidence for this one (tiny seed 8: a correct
    // pose refused, then a wrong one registered from the top 20).
    if (widen && !result.registered && !result.refused_pose_valid && shortlist.fallback_top_k > shortlist.top_k &&
        static_cast<int>(ranked.size()) > shortlist.top_k) {
      LocalizationResult wider = Attempt(query, top(shortlist.fallback_top_k));
      for (const auto& [name, ms] : result.timing_ms) wider.timing_ms[name] += ms;
      wider.fallback_reason = result.reason;
      result = std::move(wider);
    }
    result.timing_ms["retrieval"] = retrieval_ms;
    result.timing_ms["matching"] += query_index_ms;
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

  // 2D-2D matching against the retrieved images, lifted to 2D-3D and merged. The k
  // images are matched in parallel; the merge then runs in retrieval order, so the
  // correspondences do not depend on which thread finished first.
  internal::GatheredCorrespondences MatchRetrieved(const QueryContext& query,
                                                   const std::vector<RetrievalMatch>& retrieved) const {
    std::vector<std::vector<DescriptorMatch>> per_image(retrieved.size());
    std::vector<const std::vector<int32_t>*> point_ids(retrieved.size());
    auto match_image = [&](size_t r) {
      const DatabaseImageIndex& entry = database_[retrieved[r].image_index];
      per_image[r] = MatchDescriptors(*query.index, *entry.index, options_.matching);
      point_ids[r] = &entry.point_ids;
    };
    if (options_.parallel_matching) {
      tbb::parallel_for(size_t(0), retrieved.size(), match_image, tbb::simple_partitioner());
    } else {
      for (size_t r = 0; r < retrieved.size(); ++r) match_image(r);
    }
    return internal::MergeImageMatches(per_image, point_ids, query.features->keypoints, map_->points);
  }

  // The query's visual words for active search (empty: no word filter), computed
  // once per query, in the stage that first needs them.
  const std::vector<int>& WordsForSearch(const QueryContext& query) const {
    if (!query.words) {
      query.words.emplace();
      if (options_.active_search.words > 0) {
        *query.words = retrieval_->NearestWords(query.features->descriptors, options_.active_search.words);
      }
    }
    return *query.words;
  }

  // Matching, pose, active search and verification against the given retrieved
  // images.
  LocalizationResult Attempt(const QueryContext& query, const std::vector<RetrievalMatch>& retrieved) const {
    const Camera& camera = *query.camera;
    LocalizationResult result = EmptyResult(*query.features);
    auto finish = [&](const std::string& reason) {
      result.registered = reason.empty();
      result.reason = reason;
      return result;
    };
    std::vector<int> retrieved_images;
    for (const RetrievalMatch& m : retrieved) {
      result.retrieved.push_back(map_->images[m.image_index].name);
      result.retrieval_scores.push_back(m.score);
      retrieved_images.push_back(m.image_index);
    }
    // 2. Matching (a 3D point matched more than once keeps its closest descriptor).
    Timer stage;
    const internal::GatheredCorrespondences first = MatchRetrieved(query, retrieved);
    result.matches_per_image = first.matches_per_image;
    result.num_matches = static_cast<int>(first.pixels.size());
    result.timing_ms["matching"] = stage.ElapsedMs();
    stage.Restart();
    if (result.num_matches < options_.min_inliers) {
      return finish(fmt::format("too few 2D-3D matches ({} < {})", result.num_matches, options_.min_inliers));
    }
    // 3. P3P LO-RANSAC (its runner-up poses only for active search to verify).
    AbsolutePoseOptions pose_options = options_.pose;
    if (options_.active_search.rounds == 0) pose_options.ransac.max_alternatives = 0;
    const AbsolutePoseReport ransac = EstimateAbsolutePose(
        camera, first.pixels, first.points_in_world,
        internal::WithIterationCap(pose_options, options_.min_inliers, first.pixels.size()));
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
    // 4. Ceres refinement over the inliers.
    internal::Hypothesis chosen{ransac.cam_from_world, first.pixels, first.points_in_world, ransac.inlier_mask, {}};
    std::string why;
    if (!internal::RefineTwice(camera, chosen.pixels, chosen.points, options_.pose.ransac.max_error,
                               options_.refinement, &chosen.pose, &chosen.inliers, &chosen.refined, &why)) {
      return finish(why);
    }
    result.timing_ms["refinement"] = stage.ElapsedMs();
    // An unstable refinement (few, clustered correspondences) gets a second chance:
    // active search from the RANSAC pose must then succeed for the query to register.
    const bool unstable = CenterErrorM(chosen.pose, ransac.cam_from_world) > options_.max_refinement_shift_m;
    if (unstable) {
      if (options_.active_search.rounds == 0) return finish("refinement moved the RANSAC pose too far (unstable)");
      chosen.pose = ransac.cam_from_world;
      chosen.inliers = ransac.inlier_mask;
    }
    // 5. Active search: the hypotheses re-match around themselves; the rival is
    // searched the same way for the verification.
    stage.Restart();
    const internal::MatchAround match = [&](const Rigid3d& pose, double radius_px, std::vector<Eigen::Vector2d>* px,
                                            std::vector<Eigen::Vector3d>* pts) {
      const ActiveSearchQuery as_query{query.features, &query.descriptors, &WordsForSearch(query), query.camera};
      active_search_->Match(as_query, pose, retrieved_images, radius_px, px, pts);
    };
    const ActiveSearchOptions& as = options_.active_search;
    const bool search =
        as.rounds > 0 && (as.skip_inliers == 0 || ransac.num_inliers < as.skip_inliers || unstable);
    if (search) {
      chosen = internal::ChooseHypothesis(options_, pose_options, camera, match, ransac, first.pixels,
                                          first.points_in_world, std::move(chosen));
    }
    internal::Rivals rival;
    if (as.rounds > 0 && options_.verification.find_rival) {
      rival = internal::SearchRival(options_, pose_options, camera, match, first.pixels, first.points_in_world,
                                    chosen, search);
    }
    result.num_matches = static_cast<int>(chosen.pixels.size());
    result.active_search_rounds = chosen.rounds;
    result.active_search_matches = chosen.matches;
    result.timing_ms["active_search"] = stage.ElapsedMs();
    if (unstable && result.active_search_rounds == 0) {
      return finish("refinement moved the RANSAC pose too far (unstable)");
    }
    if (tentative && result.active_search_rounds == 0) {
      return finish(fmt::format("too few inliers ({} < {}; active search found no more)", ransac.num_inliers,
                                options_.min_inliers));
    }
    const Rigid3d searched_pose = chosen.pose;  // FinishPose refines it once more
    FinishPose(camera, &chosen, &result);
    if (result.num_inliers < options_.min_inliers) {
      return finish(
          fmt::format("too few inliers after refinement ({} < {})", result.num_inliers, options_.min_inliers));
    }
    if (result.inlier_ratio < options_.min_inlier_ratio) {
      return finish(fmt::format("inlier ratio {:.3f} below {:.3f}", result.inlier_ratio,
                                options_.min_inlier_ratio));
    }
    // The competitor elsewhere, only for a pose the checks above kept: its active
    // search is work a refused pose need not pay.
    stage.Restart();
    const internal::Rival elsewhere = internal::SearchElsewhere(options_, pose_options, camera, match, first.pixels,
                                                                first.points_in_world, searched_pose);
    result.timing_ms["active_search"] += stage.ElapsedMs();
    // 6. Verification: is this the place, and is the pose determined?
    Verify(query, chosen, first, rival, elsewhere, &result);
    if (result.confidence < options_.verification.min_confidence) {
      result.refused_pose_valid = true;
      result.refused_pose = result.cam_from_world;
      return finish(fmt::format("low confidence {:.2f} (< {:.2f}): {}", result.confidence,
                                options_.verification.min_confidence, result.verification.Describe()));
    }
    return finish("");
  }

  // PoseVerificationOptions' checks on the registered pose of `chosen` (in `result`).
  void Verify(const QueryContext& query, const internal::Hypothesis& chosen,
              const internal::GatheredCorrespondences& first, const internal::Rivals& rival,
              const internal::Rival& elsewhere, LocalizationResult* result) const {
    Timer stage;
    const std::vector<char> final_inliers = internal::InlierMask(*query.camera, result->cam_from_world, chosen.pixels,
                                                                 chosen.points, options_.pose.ransac.max_error);
    const internal::PoseToVerify to_verify{result->cam_from_world, result->num_inliers, result->covariance,
                                           &chosen.pixels, &final_inliers, &first.pixels, &first.points_in_world,
                                           rival.excluded, &image_centers_, rival.slid, elsewhere};
    result->verification =
        internal::VerifyPose(options_, query.features->keypoints, *query.camera, to_verify,
                             {map_.get(), &database_, &image_centers_}, query.render_grey);
    result->confidence = result->verification.confidence;
    result->timing_ms["verification"] = stage.ElapsedMs();
  }

  // The chosen hypothesis's covariance, once (the refinements of the hypotheses
  // skip it), at a last refinement over its inliers; then its inlier count, ratio
  // and mean reprojection error, over the inliers it was chosen with.
  void FinishPose(const Camera& camera, internal::Hypothesis* h, LocalizationResult* result) const {
    if (options_.refinement.compute_covariance) {
      Timer stage;
      std::vector<Eigen::Vector2d> inlier_pixels;
      std::vector<Eigen::Vector3d> inlier_points;
      internal::SelectInliers(h->pixels, h->points, h->inliers, &inlier_pixels, &inlier_points);
      const PoseRefinementReport final_refinement =
          RefineAbsolutePose(camera, inlier_pixels, inlier_points, h->pose, options_.refinement);
      if (final_refinement.success) {
        h->pose = final_refinement.cam_from_world;
        h->refined = final_refinement;
      }
      result->timing_ms["refinement"] += stage.ElapsedMs();
    }
    int count = 0;
    double error_sum = 0.0;
    for (size_t i = 0; i < h->pixels.size(); ++i) {
      if (!h->inliers[i]) continue;
      ++count;
      error_sum += std::sqrt(SquaredReprojectionError(camera, h->pose, h->pixels[i], h->points[i]));
    }
    result->num_inliers = count;
    result->inlier_ratio = double(count) / result->num_matches;
    result->reprojection_error_px = count > 0 ? error_sum / count : 0.0;
    result->covariance = h->refined.covariance;
    result->cam_from_world = h->pose;
  }

  std::shared_ptr<const MapBundle> map_;
  LocalizerOptions options_;
  std::unique_ptr<RetrievalIndex> retrieval_;
  std::vector<DatabaseImageIndex> database_;
  std::vector<Eigen::Vector3d> image_centers_;  // database camera centres (world)
  std::unique_ptr<ActiveSearch> active_search_;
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
