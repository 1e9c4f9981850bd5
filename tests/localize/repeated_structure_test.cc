// A venue with a repeated structure: two identical shop fronts on one wall of a
// corridor, the rest of it textured distinctly. A query that sees only one front
// cannot tell which it is: the localiser must refuse it (or resolve it through the
// context it sees), never register the other front's pose. Queries that also see
// the surroundings must still register.
#include <gtest/gtest.h>

#include "localize/localizer.h"
#include "tests/localize/test_scene.h"

namespace dnd {
namespace {

// A 16 x 6 x 3 m corridor along x (z up); the fronts are 3 m wide panels 5 cm in
// front of the wall y = +3, centred at x = -4.5 and x = +4.5, with one texture.
test::RoomScene TwinFrontCorridor() {
  test::RoomScene s;
  auto add = [&](Eigen::Vector3d o, Eigen::Vector3d u, Eigen::Vector3d v, double ue, double ve, uint32_t seed) {
    s.AddPlane(o, u, v, ue, ve, seed);
  };
  const Eigen::Vector3d X = Eigen::Vector3d::UnitX(), Y = Eigen::Vector3d::UnitY(), Z = Eigen::Vector3d::UnitZ();
  add({-8, -3, 0}, X, Y, 16, 6, 11);   // floor
  add({-8, -3, 0}, X, Z, 16, 3, 12);   // wall y = -3
  add({-8, 3, 0}, X, Z, 16, 3, 13);    // wall y = +3 (distinct everywhere)
  add({-8, -3, 0}, Y, Z, 6, 3, 14);    // wall x = -8
  add({8, -3, 0}, Y, Z, 6, 3, 15);     // wall x = +8
  // The twin fronts: one texture (MakeTexture's base noise comes from OpenCV's
  // global RNG, so two calls with one seed differ).
  add({-6.0, 2.95, 0.2}, X, Z, 3, 2.6, 99);
  add({3.0, 2.95, 0.2}, X, Z, 3, 2.6, 99);
  s.planes.back().texture = s.planes[s.planes.size() - 2].texture.clone();
  return s;
}

Rigid3d FacingFront(double x, double y, double yaw_offset = 0.0) {
  return test::LookingPose(Eigen::Vector3d(x, y, 1.5), M_PI / 2 + yaw_offset, 0.0);
}

class RepeatedStructureTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    scene_ = new test::RoomScene(TwinFrontCorridor());
    camera_ = new Camera(Camera::FromModel("PINHOLE", 320, 240, {256, 256, 159.5, 119.5}));
    // The mapping run walks the corridor's centre line facing the fronts' wall,
    // every 0.75 m, and back facing the other wall.
    std::vector<Rigid3d> poses;
    for (double x = -7; x <= 7.01; x += 0.75) poses.push_back(FacingFront(x, -1.0));
    for (double x = -7; x <= 7.01; x += 1.5) poses.push_back(test::LookingPose(Eigen::Vector3d(x, 1.0, 1.5), -M_PI / 2, 0.0));
    map_ = std::make_shared<MapBundle>(test::BuildRoomMap(*scene_, *camera_, poses));
  }
  static void TearDownTestSuite() {
    delete scene_;
    delete camera_;
    map_.reset();
  }
  struct Outcome {
    int registered = 0, wrong = 0, refused_ambiguous = 0;
    std::string log;
  };
  static Outcome Run(const std::vector<Rigid3d>& queries, const LocalizerOptions& options) {
    auto localizer = Localizer::Create(map_, options);
    Outcome out;
    for (const Rigid3d& gt : queries) {
      cv::Mat image;
      scene_->Render(*camera_, gt, &image);
      const LocalizationResult r = localizer->Localize(image, *camera_);
      out.log += r.Summary() + "\n";
      if (!r.registered) {
        out.refused_ambiguous += r.reason.find("low confidence") != std::string::npos;
        continue;
      }
      ++out.registered;
      out.wrong += CenterErrorM(r.cam_from_world, gt) > 0.5 || RotationErrorDeg(r.cam_from_world, gt) > 5.0;
    }
    return out;
  }
  static test::RoomScene* scene_;
  static Camera* camera_;
  static std::shared_ptr<MapBundle> map_;
};
test::RoomScene* RepeatedStructureTest::scene_ = nullptr;
Camera* RepeatedStructureTest::camera_ = nullptr;
std::shared_ptr<MapBundle> RepeatedStructureTest::map_;

// Close to a front (1.45 m), which then fills the view: the two places explain
// the same matches.
std::vector<Rigid3d> CloseUps() {
  std::vector<Rigid3d> q;
  for (const double cx : {-4.5, 4.5}) {
    for (const double dx : {-0.3, 0.0, 0.3}) q.push_back(FacingFront(cx + dx, 1.5, 0.05 * dx));
  }
  return q;
}

TEST_F(RepeatedStructureTest, WrongFrontIsRefusedNotRegistered) {
  const Outcome verified = Run(CloseUps(), LocalizerOptions{});
  EXPECT_EQ(verified.wrong, 0) << verified.log;
  // Without the verification the scene does produce wrong registrations, which is
  // what this test guards against.
  LocalizerOptions unverified;
  unverified.verification.min_confidence = 0.0;
  const Outcome plain = Run(CloseUps(), unverified);
  EXPECT_GE(plain.wrong, 1) << plain.log;
  EXPECT_GE(verified.refused_ambiguous, plain.wrong) << verified.log;
  // The other front is the competitor elsewhere, not the rival: `--no-rival` keeps it.
  LocalizerOptions no_rival;
  no_rival.verification.find_rival = false;
  const Outcome without_rival = Run(CloseUps(), no_rival);
  EXPECT_EQ(without_rival.wrong, 0) << without_rival.log;
}

// From the corridor's centre the view holds a front and its surroundings: the
// place is clear, and the verification keeps these poses.
TEST_F(RepeatedStructureTest, FrontWithContextRegisters) {
  std::vector<Rigid3d> queries;
  for (const double x : {-5.6, -3.4, 3.1, 5.3}) queries.push_back(FacingFront(x, -0.4, 0.1));
  const Outcome out = Run(queries, LocalizerOptions{});
  EXPECT_EQ(out.wrong, 0) << out.log;
  EXPECT_EQ(out.registered, static_cast<int>(queries.size())) << out.log;
}

}  // namespace
}  // namespace dnd
