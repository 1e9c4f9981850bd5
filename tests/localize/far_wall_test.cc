// A hall whose map holds only its far end: the mapping run stood near the end wall,
// and the queries look at it from 10-14 m away, so every match is to far points
// and a sideways step of the camera trades for a turn (the wrong poses of `tiny`
// seeds 2-4 on `--source sfm` maps, docs/localize.md#pose-verification). The map
// is thinned and blurred to an SfM map's density and accuracy. The localiser must
// register such a query at its pose or refuse it (here the covariance does), never
// register another pose along that trade.
#include <random>

#include <gtest/gtest.h>

#include "localize/localizer.h"
#include "tests/localize/test_scene.h"

namespace dnd {
namespace {

// A 30 x 6 x 3 m hall along x (z up), every surface textured distinctly.
test::RoomScene Hall() {
  test::RoomScene s;
  auto add = [&](Eigen::Vector3d o, Eigen::Vector3d u, Eigen::Vector3d v, double ue, double ve, uint32_t seed) {
    s.AddPlane(o, u, v, ue, ve, seed);
  };
  const Eigen::Vector3d X = Eigen::Vector3d::UnitX(), Y = Eigen::Vector3d::UnitY(), Z = Eigen::Vector3d::UnitZ();
  add({-15, -3, 0}, X, Y, 30, 6, 21);  // floor
  add({-15, -3, 0}, X, Z, 30, 3, 22);  // wall y = -3
  add({-15, 3, 0}, X, Z, 30, 3, 23);   // wall y = +3
  add({15, -3, 0}, Y, Z, 6, 3, 24);    // the end wall x = +15
  return s;
}

struct Outcome {
  int registered = 0, wrong = 0, refused = 0;
  std::string log;
};

Outcome LocaliseAll(const test::RoomScene& scene, const Camera& camera, std::shared_ptr<MapBundle> map,
            const std::vector<Rigid3d>& queries, const LocalizerOptions& options) {
  auto localizer = Localizer::Create(map, options);
  Outcome out;
  for (const Rigid3d& gt : queries) {
    cv::Mat image;
    scene.Render(camera, gt, &image);
    const LocalizationResult r = localizer->Localize(image, camera);
    out.log += r.Summary() + "\n";
    if (!r.registered) {
      out.refused += r.reason.find("low confidence") != std::string::npos;
      continue;
    }
    ++out.registered;
    const bool wrong = CenterErrorM(r.cam_from_world, gt) > 0.5 || RotationErrorDeg(r.cam_from_world, gt) > 5.0;
    out.wrong += wrong;
    if (wrong) {
      out.log += "  ^ wrong: " + std::to_string(CenterErrorM(r.cam_from_world, gt)) + " m " +
                 std::to_string(RotationErrorDeg(r.cam_from_world, gt)) + " deg\n";
    }
  }
  return out;
}

TEST(FarWall, FarOnlyMatchesNeverGiveAWrongRegisteredPose) {
  // MakeTexture draws from OpenCV's global RNG: put it back afterwards, so the
  // scenes of the tests after this one stay as they were.
  const cv::RNG saved_rng = cv::theRNG();
  const test::RoomScene scene = Hall();
  const Camera camera = Camera::FromModel("PINHOLE", 320, 240, {256, 256, 159.5, 119.5});
  std::vector<Rigid3d> mapping;
  for (double x = 9.0; x <= 12.01; x += 0.75) {
    for (const double yaw : {-0.25, 0.0, 0.25}) mapping.push_back(test::LookingPose(Eigen::Vector3d(x, 0.0, 1.5), yaw, 0.0));
  }
  auto map = std::make_shared<MapBundle>(test::BuildRoomMap(scene, camera, mapping));
  // An SfM map's density and accuracy: a sixth of the points, each off by a few cm.
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> keep(0.0, 1.0);
  std::normal_distribution<float> noise(0.f, 0.05f);
  std::vector<char> dropped(map->points.size());
  for (size_t p = 0; p < map->points.size(); ++p) {
    dropped[p] = keep(rng) > 1.0 / 6.0;
    map->points[p].point_in_world += Eigen::Vector3f(noise(rng), noise(rng), noise(rng));
  }
  for (MapImage& image : map->images) {
    for (int32_t& id : image.point_ids) {
      if (id >= 0 && dropped[id]) id = -1;
    }
  }
  std::vector<Rigid3d> queries;
  for (const double x : {1.0, 2.5, 4.0}) {
    for (const double y : {-1.5, 0.0, 1.5}) queries.push_back(test::LookingPose(Eigen::Vector3d(x, y, 1.5), -0.08 * y, 0.0));
  }
  LocalizerOptions unverified;
  unverified.verification.min_confidence = 0.0;
  const Outcome plain = LocaliseAll(scene, camera, map, queries, unverified);
  const Outcome verified = LocaliseAll(scene, camera, map, queries, LocalizerOptions{});
  // Without the verification the scene does register poses along the trade (two,
  // 0.9 m / 4 deg off, when written), which is what this test guards against.
  EXPECT_GE(plain.wrong, 1) << plain.log;
  EXPECT_EQ(verified.wrong, 0) << verified.log;
  // Each is refused with its reason, and the well-placed queries still register.
  EXPECT_GE(verified.refused, plain.wrong) << verified.log;
  EXPECT_GE(verified.registered, 3) << verified.log;
  // Without the rival (dnd localize --no-rival) as well: here the covariance refuses them.
  LocalizerOptions without_rival;
  without_rival.verification.find_rival = false;
  const Outcome no_rival = LocaliseAll(scene, camera, map, queries, without_rival);
  EXPECT_EQ(no_rival.wrong, 0) << no_rival.log;
  EXPECT_GE(no_rival.refused, plain.wrong) << no_rival.log;
  cv::theRNG() = saved_rng;
}

}  // namespace
}  // namespace dnd
