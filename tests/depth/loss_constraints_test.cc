// Known-answer tests of the two people constraints of DnD (depth/network/losses.h):
// NSC pulls a person to its ground-contact depth on a synthetic floor; FSC is zero
// for a rigidly moving person and positive when the shape changes.
#include <gtest/gtest.h>

#include "depth/network/losses.h"
#include "tests/depth/network_test_scenes.h"

namespace dnd {
namespace {

constexpr int kW = 96, kH = 72;
constexpr double kF = 80, kCy = (kH - 1) / 2.0;
constexpr double kCameraHeight = 1.5, kWall = 8.0;

// Camera 1.5 m above a floor, looking horizontally at a wall 8 m away; a person
// occupies rows 40..65 (feet on the floor at ~4.2 m) and columns 40..50.
struct FloorScene {
  torch::Tensor depth, ids, K, up;
  double contact = 0;
};

FloorScene MakeFloorScene(double person_depth) {
  FloorScene s;
  s.K = test::MakeK(kW, kH, kF);
  s.depth = torch::zeros({1, 1, kH, kW});
  s.ids = torch::zeros({1, 1, kH, kW});
  auto d = s.depth.accessor<float, 4>();
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u) {
      const double floor = v > kCy ? kCameraHeight * kF / (v - kCy) : 1e9;
      d[0][0][v][u] = float(std::min(floor, kWall));
    }
  s.ids.slice(2, 40, 66).slice(3, 40, 51).fill_(1.0);
  s.depth.slice(2, 40, 66).slice(3, 40, 51).fill_(float(person_depth));
  // Camera y points down; the venue's up is -y in this camera.
  s.up = torch::tensor({0.f, -1.f, 0.f}).view({1, 3});
  // Contact from the mean of the 3 lowest rows (63, 64, 65).
  s.contact = kCameraHeight * kF / (64.0 - kCy);
  return s;
}

TEST(LossNsc, LossIsDistanceToContactDepth) {
  const FloorScene s = MakeFloorScene(6.0);
  const LossOptions options;
  EXPECT_NEAR(NscLoss(s.depth, s.K, s.up, s.ids, options).item<double>(), 6.0 - s.contact, 1e-3);
  // A person already standing at the contact depth costs nothing.
  const FloorScene at_contact = MakeFloorScene(s.contact);
  EXPECT_NEAR(NscLoss(at_contact.depth, at_contact.K, at_contact.up, at_contact.ids, options).item<double>(), 0.0,
              1e-3);
}

TEST(LossNsc, PullsPersonDepthToContactDepth) {
  const FloorScene s = MakeFloorScene(6.5);
  const LossOptions options;
  torch::Tensor log_depth = s.depth.log().clone().set_requires_grad(true);
  torch::optim::Adam adam({log_depth}, torch::optim::AdamOptions(0.02));
  for (int i = 0; i < 300; ++i) {
    adam.zero_grad();
    NscLoss(log_depth.exp(), s.K, s.up, s.ids, options).backward();
    adam.step();
  }
  const torch::Tensor depth = log_depth.exp().detach();
  const auto person = depth.masked_select(s.ids > 0);
  EXPECT_NEAR(person.mean().item<double>(), s.contact, 0.05);
  // The floor and wall (no gradient from NSC) did not move.
  const auto rest = (depth - s.depth).abs().masked_select(s.ids <= 0);
  EXPECT_LT(rest.max().item<double>(), 1e-4);
}

TEST(LossNsc, NoFloorNoConstraint) {
  FloorScene s = MakeFloorScene(6.0);
  s.depth.fill_(5.0);  // a fronto-parallel wall only: no ground pixels
  s.depth.slice(2, 40, 66).slice(3, 40, 51).fill_(3.0);
  EXPECT_EQ(NscLoss(s.depth, s.K, s.up, s.ids, LossOptions()).item<double>(), 0.0);
}

TEST(LossNsc, GivenFloorPlaneReplacesTheEstimate) {
  // The map's floor: up = -y in this camera, 1.5 m below it (n . X + d = 0, d = 1.5).
  const torch::Tensor floor = torch::tensor({0.f, -1.f, 0.f, float(kCameraHeight)}).view({1, 4});
  FloorScene s = MakeFloorScene(6.0);
  EXPECT_NEAR(NscLoss(s.depth, s.K, s.up, s.ids, LossOptions(), floor).item<double>(), 6.0 - s.contact, 1e-3);
  // Without ground pixels in the prediction the given floor still constrains.
  s.depth.fill_(5.0);
  s.depth.slice(2, 40, 66).slice(3, 40, 51).fill_(3.0);
  EXPECT_NEAR(NscLoss(s.depth, s.K, s.up, s.ids, LossOptions(), floor).item<double>(), s.contact - 3.0, 1e-3);
  // A floor 0.5 m higher moves the contact (and the loss) accordingly.
  const torch::Tensor higher = torch::tensor({0.f, -1.f, 0.f, float(kCameraHeight - 0.5)}).view({1, 4});
  const double higher_contact = (kCameraHeight - 0.5) * kF / (64.0 - kCy);
  EXPECT_NEAR(NscLoss(s.depth, s.K, s.up, s.ids, LossOptions(), higher).item<double>(), 3.0 - higher_contact, 1e-3);
}

TEST(LossNsc, SkipsPeopleWhoseFeetAreHidden) {
  // Cut at the image border: the lowest row is the last one.
  FloorScene s = MakeFloorScene(6.0);
  s.ids.zero_();
  s.ids.slice(2, 40, kH).slice(3, 40, 51).fill_(1.0);
  EXPECT_EQ(NscLoss(s.depth, s.K, s.up, s.ids, LossOptions()).item<double>(), 0.0);
  // Standing behind person 2, whose mask continues right below person 1's lowest row.
  FloorScene t = MakeFloorScene(6.0);
  t.ids.slice(2, 66, 70).slice(3, 38, 53).fill_(2.0);
  t.depth.slice(2, 66, 70).slice(3, 38, 53).fill_(3.0);
  const double loss = NscLoss(t.depth, t.K, t.up, t.ids, LossOptions()).item<double>();
  // Only person 2 counts: its contact from rows 67..69.
  const double contact2 = kCameraHeight * kF / (68.0 - kCy);
  EXPECT_NEAR(loss, std::abs(3.0 - contact2), 1e-3);
}

// A person whose depth has a shape (a slanted, wavy front) and a texture that moves
// with it; the source frame shows it translated by (6, 3) pixels and 1.25x farther.
struct MovingPerson {
  torch::Tensor depth, image, source_depth, source_image, flow, ids;
};

MovingPerson MakeMovingPerson(bool change_shape) {
  MovingPerson m;
  m.depth = torch::full({1, 1, kH, kW}, 8.0);
  m.source_depth = torch::full({1, 1, kH, kW}, 8.0);
  m.image = torch::zeros({1, 3, kH, kW});
  m.source_image = torch::zeros({1, 3, kH, kW});
  m.ids = torch::zeros({1, 1, kH, kW});
  auto d = m.depth.accessor<float, 4>(), sd = m.source_depth.accessor<float, 4>();
  auto im = m.image.accessor<float, 4>(), sim = m.source_image.accessor<float, 4>();
  auto ids = m.ids.accessor<float, 4>();
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u) {
      const Eigen::Vector3d bg = test::Texture(0.05 * u + 10, 0.05 * v);
      for (int k = 0; k < 3; ++k) im[0][k][v][u] = sim[0][k][v][u] = float(bg[k]);
    }
  const int dx = 6, dy = 3;
  for (int v = 20; v <= 50; ++v)
    for (int u = 30; u <= 45; ++u) {
      const double shape = 3.0 + 0.2 * std::sin(0.5 * u) + 0.1 * (v - 20) / 30.0;
      d[0][0][v][u] = float(shape);
      ids[0][0][v][u] = 1;
      sd[0][0][v + dy][u + dx] = float(change_shape ? 3.75 : 1.25 * shape);
      const Eigen::Vector3d col = test::Texture(0.2 * u, 0.2 * v);
      for (int k = 0; k < 3; ++k) im[0][k][v][u] = sim[0][k][v + dy][u + dx] = float(col[k]);
    }
  m.flow = torch::zeros({1, 2, kH, kW});
  m.flow.select(1, 0).fill_(float(dx));
  m.flow.select(1, 1).fill_(float(dy));
  return m;
}

TEST(LossFsc, ZeroForRigidlyTranslatedPerson) {
  const MovingPerson m = MakeMovingPerson(false);
  EXPECT_NEAR(FscLoss(m.depth, m.source_depth, m.flow, m.image, m.source_image, m.ids, LossOptions()).item<double>(),
              0.0, 1e-5);
}

TEST(LossFsc, PositiveWhenShapeChanges) {
  const MovingPerson m = MakeMovingPerson(true);
  EXPECT_GT(FscLoss(m.depth, m.source_depth, m.flow, m.image, m.source_image, m.ids, LossOptions()).item<double>(),
            0.02);
}

TEST(LossFsc, BadFlowIsIgnored) {
  MovingPerson m = MakeMovingPerson(true);
  m.source_image.fill_(1.0);  // the flow-warped colours disagree everywhere
  EXPECT_EQ(FscLoss(m.depth, m.source_depth, m.flow, m.image, m.source_image, m.ids, LossOptions()).item<double>(),
            0.0);
}

}  // namespace
}  // namespace dnd
