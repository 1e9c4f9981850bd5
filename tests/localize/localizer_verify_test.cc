// localize/internal/verify_pose.h: the verification's scores on hand-made poses
// and correspondences with known answers.
#include "localize/internal/verify_pose.h"

#include <random>

#include <gtest/gtest.h>

#include "localize/internal/pose_steps.h"
#include "localize/internal/rival.h"
#include "tests/localize/pose_test_util.h"

namespace dnd {
namespace {

TEST(LocaliserVerify, SpreadIsTheShareOfKeypointCellsWithAnInlier) {
  const Camera camera = Camera::Pinhole(80, 60, 50, 50, 40, 30);  // 8 x 6 cells of 10 px
  const std::vector<cv::KeyPoint> keypoints = {cv::KeyPoint(cv::Point2f(5, 5), 1), cv::KeyPoint(cv::Point2f(15, 5), 1),
                                               cv::KeyPoint(cv::Point2f(75, 55), 1),
                                               cv::KeyPoint(cv::Point2f(45, 25), 1)};
  // Inliers in two keypoint cells, an outlier in a third, and an inlier in a cell
  // without keypoints, which counts too (in the localiser every inlier is a keypoint).
  const std::vector<Eigen::Vector2d> pixels = {{4, 6}, {76, 54}, {16, 4}, {25, 45}};
  const std::vector<char> inliers = {1, 1, 0, 1};
  EXPECT_DOUBLE_EQ(internal::InlierSpread(keypoints, pixels, inliers, camera, 8, 6), 3.0 / 4.0);
  EXPECT_DOUBLE_EQ(internal::InlierSpread(keypoints, pixels, {0, 0, 0, 0}, camera, 8, 6), 0.0);
  EXPECT_DOUBLE_EQ(internal::InlierSpread({}, pixels, inliers, camera, 8, 6), 0.0);
}

TEST(LocaliserVerify, InliersInUnder15PercentOfTheKeypointCellsAreRefused) {
  const Camera camera = Camera::Pinhole(80, 60, 50, 50, 40, 30);  // 8 x 6 cells of 10 px
  std::vector<cv::KeyPoint> keypoints;  // one in each of the 48 cells
  for (int y = 5; y < 60; y += 10) {
    for (int x = 5; x < 80; x += 10) keypoints.emplace_back(cv::Point2f(x, y), 1.f);
  }
  const LocalizerOptions options;  // good_spread 0.3: 0.5 at 0.15
  auto score = [&](int cells_with_inliers) {
    std::vector<Eigen::Vector2d> pixels;
    for (int c = 0; c < cells_with_inliers; ++c) pixels.emplace_back(5 + 10 * (c % 8), 5 + 10 * (c / 8));
    const std::vector<char> inliers(pixels.size(), 1);
    // No first correspondences: no competitor, only the spread is in question.
    const std::vector<Eigen::Vector2d> no_pixels;
    const std::vector<Eigen::Vector3d> no_points;
    internal::PoseToVerify p{Rigid3d(), 60, Eigen::Matrix<double, 6, 6>::Zero(), &pixels, &inliers, &no_pixels,
                             &no_points, {}};
    return internal::VerifyPose(options, keypoints, camera, p, internal::RenderMap{}, cv::Mat())
        .spread_score;
  };
  EXPECT_NEAR(score(6), (6.0 / 48) / 0.3, 1e-12);  // 0.125 of the cells: small seed 3 sfm's 0.63 m pose
  EXPECT_LT(score(6), options.verification.min_confidence);
  EXPECT_GT(score(9), options.verification.min_confidence);  // 0.19: above the first correct pose's 0.18
  EXPECT_DOUBLE_EQ(score(20), 1.0);
}

TEST(LocaliserVerify, StandardiseByMedianAndMad) {
  std::vector<double> v = {1, 2, 3, 4, 100};
  internal::Standardise(&v);  // median 3, MAD 1
  const std::vector<double> expected = {-2 / 1.4826, -1 / 1.4826, 0, 1 / 1.4826, 97 / 1.4826};
  for (size_t i = 0; i < v.size(); ++i) EXPECT_NEAR(v[i], expected[i], 1e-12) << i;
  std::vector<double> flat = {5, 5, 5};  // MAD 0, floored at 1 grey level
  internal::Standardise(&flat);
  EXPECT_EQ(flat, (std::vector<double>{0, 0, 0}));
}

// A pose, 60 exact correspondences it explains, and 30 of another place 3 m to its
// side, merged as the first correspondences of one query.
struct PoseAndPlaceElsewhere {
  Camera camera = Camera::Pinhole(640, 480, 500, 500, 320, 240);
  Rigid3d pose, elsewhere;
  test::Correspondences own;
  std::vector<Eigen::Vector2d> pixels;
  std::vector<Eigen::Vector3d> points;

  explicit PoseAndPlaceElsewhere(uint64_t seed) {
    std::mt19937_64 rng(seed);
    pose = test::RandomPose(rng);
    elsewhere = pose;
    elsewhere.translation += Eigen::Vector3d(0, 3.0, 0);
    own = test::MakeCorrespondences(camera, pose, 60, 0.0, 0.2, rng);
    const test::Correspondences other = test::MakeCorrespondences(camera, elsewhere, 30, 0.0, 0.2, rng);
    pixels = own.pixels;
    points = own.points_in_world;
    pixels.insert(pixels.end(), other.pixels.begin(), other.pixels.end());
    points.insert(points.end(), other.points_in_world.begin(), other.points_in_world.end());
  }
};

TEST(LocaliserVerify, ARepeatedPlaceIsTheCompetitorAndSetsTheConfidence) {
  const PoseAndPlaceElsewhere s(4);
  const Camera& camera = s.camera;
  const Rigid3d& pose = s.pose;
  const test::Correspondences& own = s.own;
  const LocalizerOptions options;
  const std::vector<char> inliers = internal::InlierMask(camera, pose, own.pixels, own.points_in_world, 6.0);
  internal::PoseToVerify p{pose, 60, Eigen::Matrix<double, 6, 6>::Zero(), &own.pixels, &inliers, &s.pixels, &s.points, {}};
  // Active search re-matched 45 points around the other place against the pose's 60.
  p.elsewhere = internal::Rival{true, s.elsewhere, 45, 60};
  std::vector<cv::KeyPoint> keypoints;
  for (const Eigen::Vector2d& px : s.pixels) keypoints.emplace_back(cv::Point2f(px.x(), px.y()), 1.f);
  const PoseVerification v =
      internal::VerifyPose(options, keypoints, camera, p, internal::RenderMap{}, cv::Mat());
  EXPECT_TRUE(v.checked);
  EXPECT_EQ(v.pose_inliers_first, 60);
  EXPECT_EQ(v.competitor_kind, "elsewhere");
  EXPECT_EQ(v.competitor_inliers, 45);
  EXPECT_EQ(v.competitor_pose_inliers, 60);
  EXPECT_NEAR(v.competitor_distance_m, 3.0, 0.01);
  // (60 - 45) / sqrt(105) = 1.46 sigma, under the one-sided 1.645.
  EXPECT_NEAR(v.competitor_score, 0.5 + (15 / std::sqrt(105.0) - 1.645) / 3.29, 1e-9);
  EXPECT_LT(v.competitor_score, options.verification.min_confidence);
  EXPECT_DOUBLE_EQ(v.inlier_score, 1.0);       // 60 >= good_inliers (40)
  EXPECT_DOUBLE_EQ(v.covariance_score, 1.0);   // zero covariance
  EXPECT_EQ(v.render_score, -1);               // no image: not checked
  // The confidence is the lowest score, named.
  const double lowest = std::min({v.inlier_score, v.spread_score, v.competitor_score, v.covariance_score});
  EXPECT_DOUBLE_EQ(v.confidence, lowest);
  EXPECT_EQ(v.weakest, v.competitor_score <= v.spread_score ? "competitor" : "spread");
}

// A pose, 80 exact correspondences it explains, and a rival pose 1 m to its side:
// what the rival's scoring is given.
struct PoseWithRival {
  Camera camera = Camera::Pinhole(640, 480, 500, 500, 320, 240);
  Rigid3d pose, rival_pose;
  test::Correspondences own;
  std::vector<char> inliers;

  explicit PoseWithRival(uint64_t seed) {
    std::mt19937_64 rng(seed);
    pose = test::RandomPose(rng);
    own = test::MakeCorrespondences(camera, pose, 80, 0.0, 0.2, rng);
    inliers = internal::InlierMask(camera, pose, own.pixels, own.points_in_world, 6.0);
    rival_pose = pose;
    rival_pose.translation += Eigen::Vector3d(1.0, 0, 0);
  }
  // The pose with `num_inliers`, its own correspondences as both the final and the
  // merged ones, and the two rivals (no database bound).
  internal::PoseToVerify ToVerify(int num_inliers, const internal::Rival& excluded,
                                  const internal::Rival& slid = {}) const {
    return internal::PoseToVerify{pose, num_inliers, Eigen::Matrix<double, 6, 6>::Zero(), &own.pixels, &inliers,
                                  &own.pixels, &own.points_in_world, excluded, nullptr, slid};
  }
};

TEST(LocaliserVerify, ARivalScoresByItsPoissonMargin) {
  const PoseWithRival s(8);
  const internal::PoseToVerify p = s.ToVerify(80, internal::Rival{true, s.rival_pose, 64, 100});
  PoseVerification v;
  const LocalizerOptions options;
  internal::CheckCompetitor(options, s.camera, p, &v);
  EXPECT_EQ(v.competitor_kind, "rival");
  // (100 - 64) / sqrt(164) = 2.81 sigma, over 3.29 for a full score.
  EXPECT_NEAR(v.competitor_score, (100 - 64) / std::sqrt(164.0) / 3.29, 1e-9);
  EXPECT_EQ(v.competitor_pose_inliers, 100);
}

TEST(LocaliserVerify, AWellSupportedPoseIsRefusedOnlyByARivalThatReMatchesMore) {
  const PoseWithRival s(9);
  const LocalizerOptions options;  // strong: >= 45 inliers over >= 0.25 of the cells
  auto score = [&](int num_inliers, double spread, int rival_count) {
    const internal::PoseToVerify p = s.ToVerify(num_inliers, internal::Rival{true, s.rival_pose, rival_count, 100});
    PoseVerification v;
    v.spread = spread;
    internal::CheckCompetitor(options, s.camera, p, &v);
    EXPECT_EQ(v.rival_inliers, rival_count);
    EXPECT_EQ(v.rival_pose_inliers, 100);
    EXPECT_NEAR(v.rival_distance_m, 1.0, 1e-9);
    return v.rival_score;
  };
  const double z_tie = (100 - 90) / std::sqrt(190.0);  // 0.73 sigma: a weak pose's rival wins
  EXPECT_NEAR(score(80, 0.4, 90), 0.5 + z_tie / 3.29, 1e-9);
  EXPECT_NEAR(score(44, 0.4, 90), z_tie / 3.29, 1e-9);  // too few inliers: weak
  EXPECT_NEAR(score(80, 0.2, 90), z_tie / 3.29, 1e-9);  // clustered: weak
  EXPECT_LT(score(44, 0.4, 90), options.verification.min_confidence);
  EXPECT_GT(score(80, 0.4, 90), options.verification.min_confidence);
  // A rival that re-matches more refuses even a well-supported pose.
  EXPECT_NEAR(score(80, 0.4, 110), 0.5 - 10 / std::sqrt(210.0) / 3.29, 1e-9);
  EXPECT_LT(score(80, 0.4, 110), options.verification.min_confidence);
}

TEST(LocaliserVerify, ASlideRivalRefusesEvenAWeakPoseOnlyByReMatchingMore) {
  const PoseWithRival s(10);
  const LocalizerOptions options;
  // A weak pose (30 inliers): the excluding RANSAC's rival at 90 against 100 refuses
  // it (z = 0.73 < 1.645), the same counts from a slide start do not (z > 0).
  auto score = [&](const internal::Rival& excluded, const internal::Rival& slid) {
    const internal::PoseToVerify p = s.ToVerify(30, excluded, slid);
    PoseVerification v;
    v.spread = 0.4;
    internal::CheckCompetitor(options, s.camera, p, &v);
    return v;
  };
  const double z = (100 - 90) / std::sqrt(190.0);
  const PoseVerification by_exclusion = score(internal::Rival{true, s.rival_pose, 90, 100}, {});
  EXPECT_NEAR(by_exclusion.rival_score, z / 3.29, 1e-9);
  EXPECT_LT(by_exclusion.competitor_score, options.verification.min_confidence);
  const PoseVerification by_slide = score({}, internal::Rival{true, s.rival_pose, 90, 100});
  EXPECT_NEAR(by_slide.rival_score, 0.5 + z / 3.29, 1e-9);
  EXPECT_GT(by_slide.competitor_score, options.verification.min_confidence);
  // One that re-matches more refuses it (tiny seed 2 sfm q00/000002: 115 against 91).
  const PoseVerification more = score({}, internal::Rival{true, s.rival_pose, 115, 91});
  EXPECT_DOUBLE_EQ(more.rival_score, 0.0);  // 0.5 - 1.67 / 3.29, clamped
  EXPECT_NEAR(score({}, internal::Rival{true, s.rival_pose, 105, 100}).rival_score, 0.5 - 5 / std::sqrt(205.0) / 3.29,
              1e-9);
  EXPECT_LT(more.competitor_score, options.verification.min_confidence);
  EXPECT_EQ(more.rival_inliers, 115);
  // Both found: the lower score is the rival's.
  const PoseVerification both =
      score(internal::Rival{true, s.rival_pose, 60, 100}, internal::Rival{true, s.rival_pose, 115, 91});
  EXPECT_EQ(both.rival_inliers, 115);
  EXPECT_NEAR(both.competitor_score, more.rival_score, 1e-9);
}

TEST(LocaliserVerify, ACompetitorElsewhereScoresByItsReMatchedPointsAndFarFromEveryDatabaseCameraIsNone) {
  const Camera camera = Camera::Pinhole(640, 480, 500, 500, 320, 240);
  std::mt19937_64 rng(4);
  const Rigid3d pose = test::RandomPose(rng);
  const LocalizerOptions options;  // competitor_max_database_distance_m = 10
  std::mt19937_64 local(5);
  const test::Correspondences own = test::MakeCorrespondences(camera, pose, 60, 0.0, 0.2, local);
  const std::vector<char> inliers = internal::InlierMask(camera, pose, own.pixels, own.points_in_world, 6.0);
  // The only database camera sits at the pose.
  const std::vector<Eigen::Vector3d> centers = {CameraCenterInWorld(pose)};
  auto competitor = [&](double offset_m, int its_count, int pose_count) {
    Rigid3d elsewhere = pose;
    elsewhere.translation += Eigen::Vector3d(0, offset_m, 0);
    internal::PoseToVerify p{pose,     60,      Eigen::Matrix<double, 6, 6>::Zero(), &own.pixels, &inliers,
                             &own.pixels, &own.points_in_world, {}, &centers};
    p.elsewhere = internal::Rival{true, elsewhere, its_count, pose_count};
    PoseVerification v;
    v.spread = 0.5;  // well supported: 60 inliers over half the cells
    internal::CheckCompetitor(options, camera, p, &v);
    return v;
  };
  // As many re-matched points as the pose: refused, however well it is supported
  // (the twin front); far fewer: no doubt.
  const PoseVerification tie = competitor(3.0, 100, 100);
  EXPECT_EQ(tie.competitor_kind, "elsewhere");
  EXPECT_EQ(tie.competitor_inliers, 100);
  EXPECT_EQ(tie.competitor_pose_inliers, 100);
  EXPECT_DOUBLE_EQ(tie.competitor_score, 0.0);  // 0.5 - 1.645 / 3.29
  EXPECT_DOUBLE_EQ(tie.elsewhere_score, 0.0);
  EXPECT_EQ(tie.pose_inliers_first, 60);
  const PoseVerification fewer = competitor(3.0, 10, 112);  // venue q20/000002
  EXPECT_DOUBLE_EQ(fewer.competitor_score, 1.0);
  EXPECT_NEAR(fewer.elsewhere_score, 1.0, 1e-9);
  const PoseVerification between = competitor(3.0, 64, 100);
  EXPECT_NEAR(between.competitor_score, 0.5 + ((100 - 64) / std::sqrt(164.0) - 1.645) / 3.29, 1e-9);
  // The same place 15 m away: outside the venue's cameras, ignored.
  const PoseVerification far = competitor(15.0, 100, 100);
  EXPECT_EQ(far.competitor_kind, "");
  EXPECT_EQ(far.competitor_inliers, 0);
  EXPECT_DOUBLE_EQ(far.competitor_score, 1.0);
}

TEST(LocaliserVerify, ThePlaceElsewhereIsFoundOnTheCorrespondencesThePoseDoesNotExplain) {
  const PoseAndPlaceElsewhere s(6);
  const LocalizerOptions options;
  std::vector<Eigen::Vector2d> rest_pixels;
  std::vector<Eigen::Vector3d> rest_points;
  const std::optional<Rigid3d> found = internal::FindElsewhere(options, options.pose, s.camera, s.pixels, s.points,
                                                               s.pose, &rest_pixels, &rest_points);
  ASSERT_TRUE(found.has_value());
  EXPECT_LT(CenterErrorM(*found, s.elsewhere), 0.05);
  EXPECT_EQ(rest_pixels.size(), 30u);
  // Nothing but the pose's own correspondences: no place elsewhere.
  rest_pixels.clear();
  rest_points.clear();
  EXPECT_FALSE(internal::FindElsewhere(options, options.pose, s.camera, s.own.pixels, s.own.points_in_world, s.pose,
                                       &rest_pixels, &rest_points)
                   .has_value());
}

}  // namespace
}  // namespace dnd
