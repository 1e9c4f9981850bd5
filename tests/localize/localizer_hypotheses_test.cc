// localize/internal/hypotheses.h and rival.h: active-search rounds, the choice
// between hypotheses and the rival, with a stand-in for active search that returns
// the correspondences of whichever of two known places the pose is nearer.
#include "localize/internal/hypotheses.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "localize/internal/pose_steps.h"
#include "localize/internal/rival.h"
#include "tests/localize/pose_test_util.h"

namespace dnd {
namespace {

struct TwoPlaces {
  Camera camera = Camera::Pinhole(640, 480, 500, 500, 320, 240);
  Rigid3d right, wrong;  // cam_from_world of the true place and of a look-alike 2 m away
  test::Correspondences right_many, right_few, wrong_set;
  std::vector<double> radii;  // what the stand-in was asked for
  LocalizerOptions options;

  TwoPlaces() {
    std::mt19937_64 rng(21);
    right = test::RandomPose(rng);
    wrong = right;
    wrong.translation += Eigen::Vector3d(2.0, 0.0, 0.0);
    wrong.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ())) * right.rotation;
    right_many = test::MakeCorrespondences(camera, right, 120, 0.0, 0.2, rng);
    right_few = test::MakeCorrespondences(camera, right, 30, 0.0, 0.2, rng);
    wrong_set = test::MakeCorrespondences(camera, wrong, 40, 0.0, 0.2, rng);
  }
  // Around the right place the map gives many correspondences, around the wrong
  // one only those it already had.
  internal::MatchAround Match() {
    return [this](const Rigid3d& pose, double radius_px, std::vector<Eigen::Vector2d>* px,
                  std::vector<Eigen::Vector3d>* pts) {
      radii.push_back(radius_px);
      const test::Correspondences& c = CenterErrorM(pose, right) < CenterErrorM(pose, wrong) ? right_many : wrong_set;
      *px = c.pixels;
      *pts = c.points_in_world;
    };
  }
  AbsolutePoseOptions PoseOptions() const { return options.pose; }
};

internal::Hypothesis StartAt(const TwoPlaces& s, const Rigid3d& pose, const test::Correspondences& c) {
  internal::Hypothesis h{pose, c.pixels, c.points_in_world, {}, {}};
  h.inliers = internal::InlierMask(s.camera, pose, c.pixels, c.points_in_world, 6.0);
  return h;
}

TEST(LocaliserHypotheses, SearchAroundKeepsARoundThatExplainsMore) {
  TwoPlaces s;
  Rigid3d start = s.right;
  start.translation += Eigen::Vector3d(0.05, 0.0, 0.0);
  internal::Hypothesis h = StartAt(s, start, s.right_few);
  internal::SearchAround(s.options, s.PoseOptions(), s.camera, s.Match(), &h);
  EXPECT_EQ(h.rounds, 1);  // the second round finds the same 120: not more
  EXPECT_EQ(h.kept_inliers, 120);
  EXPECT_EQ(h.matches, 120);
  EXPECT_EQ(h.pixels.size(), 120u);
  EXPECT_LT(CenterErrorM(h.pose, s.right), 0.01);
  // Radii: 4.5 deg at 500 px, then halved (down to 1.15 deg).
  ASSERT_EQ(s.radii.size(), 2u);
  EXPECT_NEAR(s.radii[0], 500 * std::tan(4.5 * M_PI / 180), 1e-9);
  EXPECT_NEAR(s.radii[1], 500 * std::tan(4.5 * M_PI / 180) / 2, 1e-9);
}

TEST(LocaliserHypotheses, SearchAroundStopsWhenTooFewAreFound) {
  TwoPlaces s;
  s.options.min_inliers = 50;  // the wrong place's 40 are too few
  internal::Hypothesis h = StartAt(s, s.wrong, s.wrong_set);
  internal::SearchAround(s.options, s.PoseOptions(), s.camera, s.Match(), &h);
  EXPECT_EQ(h.rounds, 0);
  EXPECT_EQ(h.matches, 40);
  EXPECT_EQ(h.pose.translation, s.wrong.translation);  // untouched
  EXPECT_EQ(s.radii.size(), 1u);
}

TEST(LocaliserHypotheses, TheSecondRansacsPlaceWinsWhenItReMatchesMore) {
  TwoPlaces s;
  // The first correspondences: the look-alike's 40 (the first RANSAC's model) and
  // the right place's 30, which that model rejects.
  std::vector<Eigen::Vector2d> pixels = s.wrong_set.pixels;
  std::vector<Eigen::Vector3d> points = s.wrong_set.points_in_world;
  pixels.insert(pixels.end(), s.right_few.pixels.begin(), s.right_few.pixels.end());
  points.insert(points.end(), s.right_few.points_in_world.begin(), s.right_few.points_in_world.end());
  AbsolutePoseReport ransac;
  ransac.success = true;
  ransac.cam_from_world = s.wrong;
  ransac.inlier_mask = internal::InlierMask(s.camera, s.wrong, pixels, points, 6.0);
  ransac.num_inliers = 40;
  const internal::Hypothesis primary = StartAt(s, s.wrong, {pixels, points, {}});
  const internal::Hypothesis chosen =
      internal::ChooseHypothesis(s.options, s.PoseOptions(), s.camera, s.Match(), ransac, pixels, points, primary);
  EXPECT_LT(CenterErrorM(chosen.pose, s.right), 0.01);
  EXPECT_GE(chosen.rounds, 1);
  EXPECT_EQ(chosen.kept_inliers, 120);
}

TEST(LocaliserRival, FindRivalFindsTheOtherPlaceAndNothingWithoutOne) {
  TwoPlaces s;
  std::vector<Eigen::Vector2d> pixels = s.right_many.pixels;
  std::vector<Eigen::Vector3d> points = s.right_many.points_in_world;
  // One place only: no rival (the pose's surroundings are excluded).
  EXPECT_FALSE(internal::FindRival(s.options, s.PoseOptions(), s.camera, pixels, points, s.right).has_value());
  // The look-alike's 40 beside the right place's 120: 40 >= 120 / 2 is not enough ...
  pixels.insert(pixels.end(), s.wrong_set.pixels.begin(), s.wrong_set.pixels.end());
  points.insert(points.end(), s.wrong_set.points_in_world.begin(), s.wrong_set.points_in_world.end());
  EXPECT_FALSE(internal::FindRival(s.options, s.PoseOptions(), s.camera, pixels, points, s.right).has_value());
  // ... while from the look-alike's side the right place is its rival.
  const std::optional<Rigid3d> rival = internal::FindRival(s.options, s.PoseOptions(), s.camera, pixels, points, s.wrong);
  ASSERT_TRUE(rival.has_value());
  EXPECT_LT(CenterErrorM(*rival, s.right), 0.01);
}

TEST(LocaliserRival, SearchRivalCountsBothAfterActiveSearch) {
  TwoPlaces s;
  std::vector<Eigen::Vector2d> pixels = s.wrong_set.pixels;
  std::vector<Eigen::Vector3d> points = s.wrong_set.points_in_world;
  pixels.insert(pixels.end(), s.right_few.pixels.begin(), s.right_few.pixels.end());
  points.insert(points.end(), s.right_few.points_in_world.begin(), s.right_few.points_in_world.end());
  const internal::Hypothesis chosen = StartAt(s, s.wrong, {pixels, points, {}});
  const internal::Rival rival =
      internal::SearchRival(s.options, s.PoseOptions(), s.camera, s.Match(), pixels, points, chosen, false).excluded;
  ASSERT_TRUE(rival.found);
  EXPECT_LT(CenterErrorM(rival.pose, s.right), 0.01);
  EXPECT_EQ(rival.inliers, 120);     // re-matched around the right place
  EXPECT_EQ(rival.pose_inliers, 40);  // the chosen pose, searched on a copy, keeps its 40
}

TEST(LocaliserRival, SlideStartsStepSidewaysAndKeepTheMedianDepthPointOnItsPixel) {
  std::mt19937_64 rng(12);
  const Rigid3d pose = test::RandomPose(rng);
  const Eigen::Quaterniond world_from_cam = pose.rotation.conjugate();
  const Eigen::Vector3d center = CameraCenterInWorld(pose);
  // Points at depths 10, 12 and 14 (the median 12), off the axis, and one behind.
  std::vector<Eigen::Vector3d> points;
  for (const Eigen::Vector3d& in_cam : {Eigen::Vector3d(1, 0.5, 10), Eigen::Vector3d(-2, 1, 12),
                                        Eigen::Vector3d(0.5, -1, 14), Eigen::Vector3d(0, 0, -5)}) {
    points.push_back(world_from_cam * (in_cam - pose.translation));
  }
  const Eigen::Vector3d pivot = center + 12.0 * (world_from_cam * Eigen::Vector3d::UnitZ());
  const std::vector<Rigid3d> starts = internal::SlideStarts(pose, points, 1.0);
  ASSERT_EQ(starts.size(), 4u);
  const Eigen::Vector3d sides[4] = {Eigen::Vector3d::UnitX(), -Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(),
                                    -Eigen::Vector3d::UnitY()};
  for (int k = 0; k < 4; ++k) {
    // 1 m along the camera's own x or y axis ...
    const Eigen::Vector3d step_in_cam = pose.rotation * (CameraCenterInWorld(starts[k]) - center);
    EXPECT_LT((step_in_cam - sides[k]).norm(), 1e-9) << k;
    // ... turned by atan(1 / 12) so that the pivot stays straight ahead.
    const Eigen::Vector3d pivot_in_cam = starts[k] * pivot;
    EXPECT_NEAR(pivot_in_cam.x() / pivot_in_cam.z(), 0.0, 1e-9) << k;
    EXPECT_NEAR(pivot_in_cam.y() / pivot_in_cam.z(), 0.0, 1e-9) << k;
    EXPECT_NEAR(RotationErrorDeg(starts[k], pose), std::atan(1.0 / 12.0) * 180.0 / M_PI, 1e-6) << k;
  }
  EXPECT_TRUE(internal::SlideStarts(pose, points, 0.0).empty());
  EXPECT_TRUE(internal::SlideStarts(pose, {points[3]}, 1.0).empty());  // nothing in front
}

// The slide starts are searched only while they stay in the pose's valley: each
// must keep half of the pose's inliers at active search's threshold. On a far wall
// (20-21 m) a 1 m slide turned about the median depth keeps 67-85 % of them (the
// turn matches the step only near the axis); among points at 5-5.5 m, 15-30 %.
TEST(LocaliserRival, SlideStartsAreSearchedOnlyWhereTheyKeepHalfThePosesInliers) {
  const Camera camera = Camera::Pinhole(640, 480, 500, 500, 320, 240);
  std::mt19937_64 rng(33);
  const Rigid3d pose = test::RandomPose(rng);
  LocalizerOptions options;
  options.verification.rival_slide_m = 1.0;
  for (const bool far_wall : {true, false}) {
    const test::Correspondences c = far_wall ? test::MakeCorrespondences(camera, pose, 120, 0.0, 0.0, rng, 20.0, 21.0)
                                             : test::MakeCorrespondences(camera, pose, 120, 0.0, 0.0, rng, 5.0, 5.5);
    internal::Hypothesis chosen{pose, c.pixels, c.points_in_world, {}, {}};
    chosen.inliers = internal::InlierMask(camera, pose, c.pixels, c.points_in_world, 6.0);
    std::vector<double> asked_m;  // how far from the pose each search was asked to match
    const internal::MatchAround match = [&](const Rigid3d& around, double, std::vector<Eigen::Vector2d>* px,
                                            std::vector<Eigen::Vector3d>* pts) {
      asked_m.push_back(CenterErrorM(around, pose));
      *px = c.pixels;
      *pts = c.points_in_world;
    };
    // One place only: FindRival has nothing, so every search asked for is a slide start's.
    const internal::Rivals rivals =
        internal::SearchRival(options, options.pose, camera, match, c.pixels, c.points_in_world, chosen, true);
    EXPECT_FALSE(rivals.excluded.found);
    if (far_wall) {
      const int slides = static_cast<int>(
          std::count_if(asked_m.begin(), asked_m.end(), [](double d) { return std::abs(d - 1.0) < 1e-6; }));
      EXPECT_EQ(slides, 4);  // each of the four starts searched from where it began
    } else {
      EXPECT_TRUE(asked_m.empty());
    }
    // Every point is on the pose's own minimum: no slide finds another one.
    EXPECT_FALSE(rivals.slid.found) << (far_wall ? "far wall" : "near points");
  }
}

}  // namespace
}  // namespace dnd
