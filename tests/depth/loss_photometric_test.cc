// Known-answer tests of the photometric, smoothness and sparse-depth losses and of
// normals from depth (depth/network/losses.h).
#include <gtest/gtest.h>

#include "depth/network/losses.h"
#include "tests/depth/network_test_scenes.h"

namespace dnd {
namespace {

constexpr int kW = 96, kH = 72;
constexpr double kF = 80;
const Eigen::Vector3d kPlaneN(-0.3, 0.1, 1.0);
constexpr double kPlaneC = 3.0;

struct PlanePair {
  torch::Tensor target, target_depth, K;
  std::vector<torch::Tensor> sources, source_from_target;
};

PlanePair MakePair() {
  PlanePair p;
  p.K = test::MakeK(kW, kH, kF);
  test::RenderPlane(Eigen::Matrix4d::Identity(), kW, kH, kF, kPlaneN, kPlaneC, &p.target, &p.target_depth);
  for (double dx : {-0.15, 0.2}) {
    Eigen::Matrix4d source_from_target = Eigen::Matrix4d::Identity();
    source_from_target.block<3, 3>(0, 0) = Eigen::AngleAxisd(0.03, Eigen::Vector3d::UnitY()).toRotationMatrix();
    source_from_target.block<3, 1>(0, 3) = Eigen::Vector3d(dx, 0.05, 0.1);
    torch::Tensor img, dep;
    test::RenderPlane(source_from_target, kW, kH, kF, kPlaneN, kPlaneC, &img, &dep);
    p.sources.push_back(img);
    p.source_from_target.push_back(test::PoseTensor(source_from_target));
  }
  return p;
}

TEST(LossPhotometric, NearZeroForTrueDepthAndGrowsWithWrongScale) {
  const PlanePair p = MakePair();
  const auto no_people = torch::zeros_like(p.target_depth);
  const double truth =
      PhotometricLoss(p.target, p.sources, p.source_from_target, p.target_depth, p.K, no_people, 0.85).item<double>();
  EXPECT_LT(truth, 0.01);
  double previous = truth;
  for (double scale : {1.1, 1.3, 1.6}) {
    const double wrong = PhotometricLoss(p.target, p.sources, p.source_from_target, p.target_depth * scale, p.K,
                                         no_people, 0.85)
                             .item<double>();
    EXPECT_GT(wrong, previous) << "scale " << scale;
    previous = wrong;
  }
  EXPECT_GT(previous, 5 * truth + 0.02);
}

TEST(LossPhotometric, PersonPixelsAreExcluded) {
  const PlanePair p = MakePair();
  // Corrupt the target inside a "person" and mark it: the loss must not see it.
  torch::Tensor target = p.target.clone();
  auto ids = torch::zeros_like(p.target_depth);
  target.slice(2, 20, 50).slice(3, 30, 60).fill_(0.0);
  ids.slice(2, 20, 50).slice(3, 30, 60).fill_(1.0);
  const double masked =
      PhotometricLoss(target, p.sources, p.source_from_target, p.target_depth, p.K, ids, 0.85).item<double>();
  const double unmasked = PhotometricLoss(target, p.sources, p.source_from_target, p.target_depth, p.K,
                                          torch::zeros_like(ids), 0.85)
                              .item<double>();
  EXPECT_LT(masked, 0.02);
  EXPECT_GT(unmasked, 3 * masked);
}

TEST(LossPhotometric, WarpWithTrueDepthReproducesTarget) {
  const PlanePair p = MakePair();
  torch::Tensor valid;
  auto warped = WarpToTarget(p.sources[1], p.target_depth, p.K, p.source_from_target[1], &valid);
  const double err = ((warped - p.target).abs() * valid).sum().item<double>() / (3 * valid.sum().item<double>());
  EXPECT_LT(err, 0.01);
  EXPECT_GT(valid.mean().item<double>(), 0.7);
}

TEST(LossSmoothness, ZeroOnConstantDepthPositiveOnNoise) {
  const PlanePair p = MakePair();
  const auto constant = torch::full({1, 1, kH, kW}, 2.5);
  EXPECT_NEAR(SmoothnessLoss(constant, p.target).item<double>(), 0.0, 1e-7);
  torch::manual_seed(3);
  const auto noisy = constant + 0.5 * torch::rand({1, 1, kH, kW});
  EXPECT_GT(SmoothnessLoss(noisy, p.target).item<double>(), 0.01);
  // Mean-normalised: a global scale of the depth does not change it.
  EXPECT_NEAR(SmoothnessLoss(noisy * 3.0, p.target).item<double>(), SmoothnessLoss(noisy, p.target).item<double>(),
              1e-5);
}

TEST(LossSparseDepth, L1OverValidUnmaskedPixelsOnly) {
  auto depth = torch::full({1, 1, 4, 4}, 2.0);
  auto prior = torch::zeros({1, 1, 4, 4});
  prior[0][0][0][0] = 3.0;   // |2-3| = 1
  prior[0][0][1][1] = 2.5;   // 0.5
  prior[0][0][2][2] = 10.0;  // masked out
  auto weight = torch::ones({1, 1, 4, 4});
  weight[0][0][2][2] = 0;
  EXPECT_NEAR(SparseDepthLoss(depth, prior, weight).item<double>(), 0.75, 1e-6);
  EXPECT_EQ(SparseDepthLoss(depth, torch::zeros_like(prior), weight).item<double>(), 0.0);
}

TEST(LossNormals, PlanarDepthGivesPlaneNormal) {
  const PlanePair p = MakePair();
  const auto normals = NormalsFromDepth(p.target_depth, p.K);
  // Oriented towards the camera: n . X = c > 0 for the plane, so expect -n.
  const Eigen::Vector3d expected = -kPlaneN.normalized();
  auto acc = normals.accessor<float, 4>();
  double worst = 0;
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u) {
      const Eigen::Vector3d n(acc[0][0][v][u], acc[0][1][v][u], acc[0][2][v][u]);
      worst = std::max(worst, std::acos(std::min(1.0, n.dot(expected))) * 180 / M_PI);
    }
  EXPECT_LT(worst, 0.5) << "degrees";
}

}  // namespace
}  // namespace dnd
