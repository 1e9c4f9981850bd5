// The analytic people model on a synthetic floor with a standing box "person":
// the person's depth is the floor depth at its contact.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "core/error.h"
#include "depth/baselines/ip_basic.h"
#include "depth/people/ground_contact.h"
#include "depth/people/internal/person_head.h"

namespace dnd {
namespace {

constexpr int kW = 320, kH = 240;
const Plane3d kFloor(Eigen::Vector3d::UnitZ(), 0.0);  // the scene's floor z = 0

// World: z up, floor z = 0, back wall y = 10, a box person with its front face at
// y = person_y, x in [-0.3, 0.3], z in [0, 1.7]. The camera stands at height 1.5 m
// looking along +y, pitched down by `pitch_deg`.
struct Scene {
  Camera camera = Camera::Pinhole(kW, kH, 250, 250, 159.5, 119.5);
  Rigid3d cam_from_world;
  cv::Mat depth, person;  // GT z-depth; CV_16U person mask (1 = person)
};

// A person's front face stands at y; a plain box (x in x0 +- 0.3, z in [0, 1.7]),
// or a body with a neck and a head: body +-0.3 to 1.58 m, neck +-0.05 to 1.65 m,
// head +-0.11 (0.22 m wide) to 1.9 m.
struct PersonBox {
  double y = 4.0, x = 0.0;
  bool head = false;
  double body_half_width = 0.3;
  double HalfWidthAt(double z) const {
    if (z < 0) return -1;
    if (!head) return z <= 1.7 ? body_half_width : -1;
    if (z <= 1.58) return body_half_width;
    if (z <= 1.65) return 0.05;
    return z <= 1.9 ? 0.11 : -1;
  }
};

Scene MakeScene(double pitch_deg, const std::vector<PersonBox>& people) {
  Scene scene;
  Eigen::Matrix3d level;  // rows: camera x, y (down), z (forward) in world coordinates
  level << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  const Eigen::Matrix3d pitch = Eigen::AngleAxisd(pitch_deg * M_PI / 180, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const Eigen::Matrix3d R = pitch * level;  // pitching down: camera rotates about its x axis
  const Eigen::Vector3d centre(0, 0, 1.5);
  scene.cam_from_world = Rigid3d::FromMatrix(R, -R * centre);
  scene.depth = cv::Mat(kH, kW, CV_32F, cv::Scalar(0));
  scene.person = cv::Mat(kH, kW, CV_16U, cv::Scalar(0));
  const Eigen::Matrix3d Rt = R.transpose();
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u) {
      const Eigen::Vector3d ray_cam = scene.camera.CamFromImg(Eigen::Vector2d(u, v));
      const Eigen::Vector3d dir = Rt * ray_cam;  // world direction, scaled so that z_cam = 1
      double best = 1e9;
      int person_id = 0;
      if (dir.z() < 0) best = std::min(best, -centre.z() / dir.z());             // floor
      if (dir.y() > 0) best = std::min(best, (10.0 - centre.y()) / dir.y());      // wall
      for (size_t i = 0; i < people.size() && dir.y() > 0; ++i) {
        const double t = (people[i].y - centre.y()) / dir.y();
        const Eigen::Vector3d hit = centre + t * dir;
        if (std::abs(hit.x() - people[i].x) <= people[i].HalfWidthAt(hit.z()) && t < best)
          best = t, person_id = static_cast<int>(i) + 1;
      }
      if (best < 1e9) scene.depth.at<float>(v, u) = static_cast<float>(best);
      scene.person.at<uint16_t>(v, u) = static_cast<uint16_t>(person_id);
    }
  return scene;
}

Scene MakeScene(double pitch_deg, double person_y) { return MakeScene(pitch_deg, {PersonBox{person_y}}); }

CompletionInput PriorFromScene(const Scene& scene, double fraction, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uniform(0, 1);
  CompletionInput input;
  input.camera = scene.camera;
  input.cam_from_world = scene.cam_from_world;
  input.image = cv::Mat(kH, kW, CV_8UC3, cv::Scalar(100, 100, 100));
  input.person_mask = scene.person;
  input.sparse_depth = cv::Mat(kH, kW, CV_32F, cv::Scalar(0));
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u)
      if (!scene.person.at<uint16_t>(v, u) && uniform(rng) < fraction)
        input.sparse_depth.at<float>(v, u) = scene.depth.at<float>(v, u);
  return input;
}

double MaxPersonRelError(const cv::Mat& pred, const Scene& scene) {
  double worst = 0;
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u)
      if (scene.person.at<uint16_t>(v, u)) {
        const double g = scene.depth.at<float>(v, u);
        worst = std::max(worst, std::abs(pred.at<float>(v, u) - g) / g);
      }
  return worst;
}

TEST(BaselineGroundContact, LevelCameraGivesContactDepth) {
  const Scene scene = MakeScene(0, 4.0);
  CompletionInput input = PriorFromScene(scene, 0.02, 1);
  input.floor_plane_in_world = kFloor;
  GroundContactReport report;
  const cv::Mat pred = GroundContactComplete(input, {}, &report);
  ASSERT_EQ(report.people.size(), 1u);
  EXPECT_NEAR(report.people[0].contact_depth, 4.0, 0.05);
  EXPECT_EQ(report.floor_source, "input");
  // Level camera: the front face is fronto-parallel, every person pixel is 4 m.
  EXPECT_LT(MaxPersonRelError(pred, scene), 0.0125);
  EXPECT_EQ(cv::countNonZero(pred > 0), kW * kH);

  // The prior alone knows nothing of the person: IP-Basic fills it from the wall
  // and floor behind, far off.
  const cv::Mat background = IpBasicComplete(input.sparse_depth);
  EXPECT_GT(MaxPersonRelError(background, scene), 0.3);
}

TEST(BaselineGroundContact, PitchedCameraUsesAVerticalBillboard) {
  const Scene scene = MakeScene(20, 3.0);
  CompletionInput input = PriorFromScene(scene, 0.02, 2);
  input.floor_plane_in_world = kFloor;
  const cv::Mat pred = GroundContactComplete(input);
  EXPECT_LT(MaxPersonRelError(pred, scene), 0.02);
  // A constant-depth person would be wrong by more at its head.
  GroundContactOptions flat;
  flat.people.painting.vertical_billboard = false;
  EXPECT_GT(MaxPersonRelError(GroundContactComplete(input, flat), scene), 0.1);
}

TEST(BaselineGroundContact, FloorEstimatedFromThePrior) {
  const Scene scene = MakeScene(15, 5.0);
  CompletionInput input = PriorFromScene(scene, 0.03, 3);  // no floor plane given
  GroundContactReport report;
  const cv::Mat pred = GroundContactComplete(input, {}, &report);
  EXPECT_EQ(report.floor_source, "estimated");
  EXPECT_NEAR(report.floor_plane_in_world->normal().z(), 1.0, 1e-3);
  EXPECT_NEAR(report.floor_plane_in_world->offset(), 0.0, 0.02);
  EXPECT_LT(MaxPersonRelError(pred, scene), 0.03);
}

TEST(BaselineGroundContact, WithoutMaskItIsTheBackgroundCompletion) {
  const Scene scene = MakeScene(0, 4.0);
  CompletionInput input = PriorFromScene(scene, 0.02, 4);
  input.person_mask = cv::Mat();
  const cv::Mat pred = GroundContactComplete(input);
  const cv::Mat background = IpBasicComplete(input.sparse_depth);
  EXPECT_EQ(cv::norm(pred, background, cv::NORM_INF), 0.0);
}

double MeanPersonRelError(const cv::Mat& pred, const Scene& scene, int id) {
  double sum = 0;
  int n = 0;
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u)
      if (scene.person.at<uint16_t>(v, u) == id) {
        const double g = scene.depth.at<float>(v, u);
        sum += std::abs(pred.at<float>(v, u) - g) / g, ++n;
      }
  return n ? sum / n : 0;
}

// One person with a head `y` m in front of the level camera, the floor known.
struct OnePersonCompleted {
  Scene scene;
  GroundContactReport report;
  cv::Mat pred;
  explicit OnePersonCompleted(double y) : scene(MakeScene(0, {PersonBox{y, 0.0, true}})) {
    CompletionInput input = PriorFromScene(scene, 0.02, 5);
    input.floor_plane_in_world = kFloor;
    pred = GroundContactComplete(input, {}, &report);
  }
};

TEST(BaselineGroundContact, PersonCutByTheBottomBorderGetsItsDepthFromTheHead) {
  // 1.2 m in front of a level camera at 1.5 m: the feet are below the image.
  const auto& [scene, report, pred] = OnePersonCompleted(1.2);
  ASSERT_EQ(report.people.size(), 1u);
  EXPECT_TRUE(report.people[0].touches_border);
  EXPECT_EQ(report.people[0].depth_source, PersonDepthSource::kHead);
  EXPECT_NEAR(report.people[0].head_width_px, 250 * 0.22 / 1.2, 2.0);
  EXPECT_LT(MeanPersonRelError(pred, scene, 1), 0.05);
  // The old rule (contact at the lowest visible row) puts it at the floor depth of
  // the bottom row, 1.6 m.
  EXPECT_GT(report.people[0].contact_depth, 1.5);
}

TEST(BaselineGroundContact, NearPersonCutAtTopAndBottomGetsItsDepthFromTheHeadAboveItsNeck) {
  // 0.6 m in front of the camera: the top row is at 1.79 m, in the head (1.65-1.9 m),
  // the bottom one at 1.21 m, so crown and feet are out of view. The head's visible
  // rows are as wide as the head, and the neck below them says it is one.
  const auto& [scene, report, pred] = OnePersonCompleted(0.6);
  ASSERT_EQ(report.people.size(), 1u);
  EXPECT_EQ(report.people[0].depth_source, PersonDepthSource::kHead);
  EXPECT_NEAR(report.people[0].head_width_px, 250 * 0.22 / 0.6, 2.0);
  EXPECT_LT(MeanPersonRelError(pred, scene, 1), 0.05);
  // Without the head, the floor seen past its bottom row only bounds it, ~3 m away.
  EXPECT_GT(report.people[0].contact_depth, 2.5);
}

TEST(BaselineGroundContact, PersonBehindAnotherIsNotPushedToTheFloorBeyond) {
  // Person 2 at 5.5 m stands behind a broad person 1 at 3.3 m: only its head shows,
  // right above person 1's shoulder, so its lowest visible pixels lie on person 1
  // (and the ray through them rises above the horizon: no floor contact at all).
  const Scene scene = MakeScene(0, {PersonBox{3.3, 0.0, true, 0.4}, PersonBox{5.5, 0.33, true}});
  CompletionInput input = PriorFromScene(scene, 0.02, 6);
  input.floor_plane_in_world = kFloor;
  GroundContactReport report;
  const cv::Mat pred = GroundContactComplete(input, {}, &report);
  ASSERT_EQ(report.people.size(), 2u);
  for (const PersonContact& p : report.people) {
    if (p.instance == 1) {
      EXPECT_EQ(p.depth_source, PersonDepthSource::kContact);
      EXPECT_FALSE(p.occluded_below);
    } else {
      EXPECT_TRUE(p.occluded_below);
      EXPECT_EQ(p.depth_source, PersonDepthSource::kHead);
    }
  }
  EXPECT_LT(MeanPersonRelError(pred, scene, 1), 0.02);
  EXPECT_LT(MeanPersonRelError(pred, scene, 2), 0.12);  // a 10 px head, +-1 px
}

// Two people cut by the bottom border whose masks merge into one instance (as a
// segmenter's do): measured in the mask, their joint width puts both far too near.
// The segmenter's per-pixel head widths (here the true ones) recover each depth.
TEST(BaselineGroundContact, LearnedHeadWidthsSeparateMergedPeopleWithHiddenFeet) {
  const Scene scene = MakeScene(0, {PersonBox{1.2, -0.25, true}, PersonBox{1.6, 0.35, true}});
  CompletionInput input = PriorFromScene(scene, 0.02, 7);
  input.floor_plane_in_world = kFloor;
  cv::Mat merged;  // a new buffer: input.person_mask shares the scene's
  cv::Mat(scene.person > 0).convertTo(merged, CV_16U, 1.0 / 255);
  input.person_mask = merged;
  ASSERT_EQ(cv::countNonZero(input.person_mask == 1), cv::countNonZero(scene.person > 0));
  ASSERT_GT(cv::countNonZero(scene.person == 2), 1000) << cv::countNonZero(scene.person == 1);
  GroundContactOptions measured;
  measured.people.head.learned = LearnedHead::kOff;
  EXPECT_GT(MeanPersonRelError(GroundContactComplete(input, measured), scene, 2), 0.15);

  input.person_head_width = cv::Mat(kH, kW, CV_32F, cv::Scalar(0));
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u)
      if (const int id = scene.person.at<uint16_t>(v, u))
        input.person_head_width.at<float>(v, u) = static_cast<float>(250 * 0.22 / (id == 1 ? 1.2 : 1.6));
  GroundContactOptions per_pixel;
  per_pixel.people.head.learned = LearnedHead::kPixel;
  GroundContactReport report;
  const cv::Mat pred = GroundContactComplete(input, per_pixel, &report);
  ASSERT_EQ(report.people.size(), 1u);
  EXPECT_EQ(report.people[0].depth_source, PersonDepthSource::kLearnedHead);
  EXPECT_LT(MeanPersonRelError(pred, scene, 1), 0.03);
  EXPECT_LT(MeanPersonRelError(pred, scene, 2), 0.03);
  // One depth per instance: the median width, right for the larger person only.
  GroundContactOptions per_instance;
  per_instance.people.head.learned = LearnedHead::kInstance;
  const cv::Mat one = GroundContactComplete(input, per_instance);
  EXPECT_LT(MeanPersonRelError(one, scene, 1), 0.03);
  EXPECT_GT(MeanPersonRelError(one, scene, 2), 0.2);
}

// A near person (0.9 m) merged with one three times as far (2.7 m), both cut by
// the bottom border, with noisy learned widths (8 % per pixel): their widths spread
// by ln 3, so the instance is painted per pixel and each keeps its depth. One
// person alone, with the same noise, is painted at one depth.
TEST(BaselineGroundContact, WidelySpreadLearnedWidthsArePaintedPerPixelAndOnePersonsAreNot) {
  const double near_y = 0.9, far_y = 2.7;
  const Scene scene = MakeScene(0, {PersonBox{near_y, -0.35, true}, PersonBox{far_y, 0.45, true}});
  CompletionInput input = PriorFromScene(scene, 0.02, 11);
  input.floor_plane_in_world = kFloor;
  cv::Mat merged;
  cv::Mat(scene.person > 0).convertTo(merged, CV_16U, 1.0 / 255);
  input.person_mask = merged;
  ASSERT_GT(cv::countNonZero(scene.person == 1), 1000);
  ASSERT_GT(cv::countNonZero(scene.person == 2), 300);
  std::mt19937 rng(12);
  std::normal_distribution<double> noise(0, 0.08);
  input.person_head_width = cv::Mat(kH, kW, CV_32F, cv::Scalar(0));
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u)
      if (const int id = scene.person.at<uint16_t>(v, u))
        input.person_head_width.at<float>(v, u) =
            static_cast<float>(250 * 0.22 / (id == 1 ? near_y : far_y) * std::exp(noise(rng)));
  GroundContactOptions options;  // kInstance with the spread rule
  const cv::Mat pred = GroundContactComplete(input, options);
  EXPECT_LT(MeanPersonRelError(pred, scene, 1), 0.06);
  EXPECT_LT(MeanPersonRelError(pred, scene, 2), 0.06);
  GroundContactOptions one_depth = options;
  one_depth.people.head.per_pixel_spread = 0;
  const cv::Mat one = GroundContactComplete(input, one_depth);
  EXPECT_GT(std::max(MeanPersonRelError(one, scene, 1), MeanPersonRelError(one, scene, 2)), 0.4);

  // The near person alone: the noise spreads its widths by about 0.2, under 0.8.
  CompletionInput alone = input;
  alone.person_mask = cv::Mat(scene.person == 1) / 255;
  alone.person_mask.convertTo(alone.person_mask, CV_16U);
  const cv::Mat single = GroundContactComplete(alone, options);
  double lo = 1e9, hi = 0;
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u)
      if (scene.person.at<uint16_t>(v, u) == 1) {
        lo = std::min<double>(lo, single.at<float>(v, u));
        hi = std::max<double>(hi, single.at<float>(v, u));
      }
  EXPECT_EQ(lo, hi) << "one person, one depth";
  EXPECT_NEAR(lo, near_y, 0.05 * near_y);
}

// A very near person (0.6 m) of whom the mask holds only a band of the body: the
// band's lowest row meets the floor metres behind it, which the learned widths
// (those of a person 0.6 m away) contradict, so it is painted from them.
TEST(BaselineGroundContact, AContactTheLearnedScaleContradictsIsNoContact) {
  const double near_y = 0.6;
  const Scene scene = MakeScene(0, {PersonBox{near_y, 0.0, true}});
  CompletionInput input = PriorFromScene(scene, 0.02, 13);
  input.floor_plane_in_world = kFloor;
  cv::Mat band(kH, kW, CV_16U, cv::Scalar(0));
  for (int v = 125; v < 175; ++v)
    for (int u = 0; u < kW; ++u)
      if (scene.person.at<uint16_t>(v, u) == 1) band.at<uint16_t>(v, u) = 1;
  ASSERT_GT(cv::countNonZero(band), 2000);
  input.person_mask = band;
  input.person_head_width = cv::Mat(kH, kW, CV_32F, cv::Scalar(0));
  input.person_head_width.setTo(250 * 0.22 / near_y, band > 0);
  auto band_error = [&](const cv::Mat& pred) {
    double sum = 0;
    int n = 0;
    for (int v = 0; v < kH; ++v)
      for (int u = 0; u < kW; ++u)
        if (band.at<uint16_t>(v, u)) sum += std::abs(pred.at<float>(v, u) - scene.depth.at<float>(v, u)) /
                                            scene.depth.at<float>(v, u), ++n;
    return sum / n;
  };
  GroundContactOptions options;
  GroundContactReport report;
  const cv::Mat checked = GroundContactComplete(input, options, &report);
  ASSERT_EQ(report.people.size(), 1u);
  EXPECT_EQ(report.people[0].depth_source, PersonDepthSource::kLearnedHead);
  EXPECT_LT(band_error(checked), 0.03);
  GroundContactOptions unchecked = options;
  unchecked.people.head.contact_scale_check = 0;
  GroundContactReport unchecked_report;
  const cv::Mat trusted = GroundContactComplete(input, unchecked, &unchecked_report);
  EXPECT_EQ(unchecked_report.people[0].depth_source, PersonDepthSource::kContact);
  EXPECT_GT(band_error(trusted), 3.0);  // painted at the floor 5-9 m away
}

TEST(BaselineGroundContact, LearnedHeadWidthsOfAnotherSizeAreRefused) {
  const Scene scene = MakeScene(0, 4.0);
  CompletionInput input = PriorFromScene(scene, 0.02, 8);
  input.person_head_width = cv::Mat(kH / 2, kW / 2, CV_32F, cv::Scalar(10));
  EXPECT_THROW(GroundContactComplete(input), InputError);
}

// A segmenter's false positive on the back wall (10 m): its lowest row meets the
// floor at 12.3 m, behind the wall points it hides, so it is no person. It leaves
// the mask and its wall points return to the prior; the real person stays.
TEST(BaselineGroundContact, AnOccluderBehindTheMapItHidesIsRefuted) {
  const Scene scene = MakeScene(0, {PersonBox{4.0, -1.0}});
  CompletionInput input = PriorFromScene(scene, 0.05, 9);
  input.floor_plane_in_world = kFloor;
  const cv::Rect fake(200, 110, 40, 41);  // rows 110-150, right of the person, on the wall
  cv::Mat mask = scene.person.clone();
  mask(fake).setTo(2);
  input.person_mask = mask;
  input.occluded_depth = cv::Mat(kH, kW, CV_32F, cv::Scalar(0));
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u)
      if (mask.at<uint16_t>(v, u) && (v * kW + u) % 7 == 0)  // a sparse map behind both
        input.occluded_depth.at<float>(v, u) = scene.depth.at<float>(v, u) + (mask.at<uint16_t>(v, u) == 1 ? 3.f : 0.f);
  input.sparse_depth.setTo(0, mask == 2);
  auto wall_error = [&](const cv::Mat& pred) {
    double sum = 0;
    for (int v = fake.y; v < fake.y + fake.height; ++v)
      for (int u = fake.x; u < fake.x + fake.width; ++u) sum += std::abs(pred.at<float>(v, u) - 10.0) / 10.0;
    return sum / fake.area();
  };

  GroundContactReport report;
  const cv::Mat pred = GroundContactComplete(input, {}, &report);
  // The refuted one left before painting and is reported last, with nothing painted.
  ASSERT_EQ(report.people.size(), 2u);
  EXPECT_EQ(report.people[0].depth_source, PersonDepthSource::kContact);
  EXPECT_EQ(report.people[1].instance, 2);
  EXPECT_EQ(report.people[1].depth_source, PersonDepthSource::kRefuted);
  EXPECT_EQ(report.people[1].depth, 0.0);
  // Callers of the completer see the same, by instance.
  const std::vector<PersonDepth> people = PersonDepths(report);
  ASSERT_EQ(people.size(), 2u);
  EXPECT_EQ(people[1].source, "refuted");
  EXPECT_EQ(people[1].pixels, fake.area());
  EXPECT_LT(MeanPersonRelError(pred, scene, 1), 0.02);
  EXPECT_LT(wall_error(pred), 0.03);

  CompletionInput restored = input;
  EXPECT_EQ(RestoreRefutedOccluders(&restored, {}), 1);
  EXPECT_EQ(cv::countNonZero(restored.person_mask == 2), 0);
  EXPECT_EQ(cv::countNonZero(mask == 2), fake.area());  // the caller's mask is untouched
  EXPECT_GT(cv::countNonZero(restored.sparse_depth(fake) > 0), 200);

  GroundContactOptions trusting;
  trusting.people.verification.refute_margin = -1;
  EXPECT_GT(wall_error(GroundContactComplete(input, trusting)), 0.15);
}

TEST(PersonHead, WidestRowsAboveTheNeck) {
  // A 12 px wide head over 14 rows, a 4 px neck, then a 40 px body.
  std::vector<int> rows;
  for (int i = 0; i < 14; ++i) rows.push_back(i < 3 ? 6 + 2 * i : 12);
  for (int i = 0; i < 3; ++i) rows.push_back(4);
  for (int i = 0; i < 50; ++i) rows.push_back(40);
  const PersonHead head = MeasureHead(rows, 30);
  EXPECT_EQ(head.width_px, 12);
  EXPECT_EQ(head.row, 33);
  EXPECT_EQ(head.last_row, 44);  // the neck's first row
  EXPECT_TRUE(head.neck);
  // No neck: a box gives its width but stops after about 1.6 widths of rows.
  const PersonHead box = MeasureHead(std::vector<int>(100, 10), 0);
  EXPECT_EQ(box.width_px, 10);
  EXPECT_LE(box.last_row, 17);
  EXPECT_FALSE(box.neck);
}

}  // namespace
}  // namespace dnd
