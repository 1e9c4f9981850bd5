#include "mapping/metric_alignment.h"

#include <random>

#include <gtest/gtest.h>

namespace dnd {
namespace {

Sim3d KnownSim3() {
  Sim3d s;
  s.scale = 2.7;
  s.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(1.1, Eigen::Vector3d(0.3, -0.5, 0.8).normalized()));
  s.translation = Eigen::Vector3d(1.5, -2.0, 0.25);
  return s;
}

std::vector<Eigen::Vector3d> RandomPoints(int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-3, 3);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < n; ++i) pts.emplace_back(u(rng), u(rng), u(rng));
  return pts;
}

TEST(MetricAlignment, UmeyamaRecoversAKnownSimilarityExactly) {
  const Sim3d truth = KnownSim3();
  const auto src = RandomPoints(10, 1);
  std::vector<Eigen::Vector3d> dst;
  for (const auto& p : src) dst.push_back(truth * p);
  Sim3d est;
  ASSERT_TRUE(EstimateSim3Umeyama(src, dst, &est));
  EXPECT_NEAR(est.scale, truth.scale, 1e-12);
  EXPECT_NEAR(est.rotation.angularDistance(truth.rotation), 0.0, 1e-12);
  EXPECT_NEAR((est.translation - truth.translation).norm(), 0.0, 1e-11);
}

TEST(MetricAlignment, UmeyamaRejectsDegenerateInput) {
  Sim3d est;
  EXPECT_FALSE(EstimateSim3Umeyama({{0, 0, 0}, {1, 0, 0}}, {{0, 0, 0}, {1, 0, 0}}, &est));
  EXPECT_FALSE(EstimateSim3Umeyama({{0, 0, 0}, {1, 1, 1}, {2, 2, 2}}, {{0, 0, 0}, {1, 1, 1}, {2, 2, 2}}, &est));
}

TEST(MetricAlignment, RansacIgnoresOutliers) {
  const Sim3d truth = KnownSim3();
  const auto src = RandomPoints(40, 2);
  std::vector<Eigen::Vector3d> dst;
  std::mt19937_64 rng(3);
  std::normal_distribution<double> noise(0, 0.002);
  for (size_t i = 0; i < src.size(); ++i) {
    Eigen::Vector3d p = truth * src[i] + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    if (i % 3 == 0) p += Eigen::Vector3d(0.5 + i * 0.1, -1.0, 2.0);  // a third are gross outliers
    dst.push_back(p);
  }
  const Sim3RansacResult r = EstimateSim3Ransac(src, dst);
  ASSERT_TRUE(r.success) << r.reason;
  EXPECT_EQ(r.num_inliers, 26);
  for (size_t i = 0; i < src.size(); ++i) EXPECT_EQ(r.inliers[i] != 0, i % 3 != 0) << i;
  EXPECT_NEAR(r.sim3.scale, truth.scale, 0.005);
  EXPECT_LT(r.sim3.rotation.angularDistance(truth.rotation), 1e-3);
  EXPECT_LT(r.rms_error_m, 0.006);
}

TEST(MetricAlignment, RansacReportsFailureWithAReason) {
  const auto src = RandomPoints(2, 4);
  const Sim3RansacResult r = EstimateSim3Ransac(src, src);
  EXPECT_FALSE(r.success);
  EXPECT_FALSE(r.reason.empty());
  // Unrelated point sets: no similarity explains more than 3 of them.
  const Sim3RansacResult u = EstimateSim3Ransac(RandomPoints(30, 5), RandomPoints(30, 6), [] {
    Sim3RansacOptions o;
    o.max_error_m = 0.01;
    o.min_inliers = 6;
    return o;
  }());
  EXPECT_FALSE(u.success);
}

TEST(MetricAlignment, TransformPoseKeepsProjectionsAndScalesDepth) {
  const Sim3d s = KnownSim3();
  const Rigid3d cam_from_src(Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitY())),
                             Eigen::Vector3d(0.2, 0.1, 3.0));
  const Rigid3d cam_from_dst = s.TransformPose(cam_from_src);
  for (const auto& p : RandomPoints(5, 7)) {
    const Eigen::Vector3d a = cam_from_src * p;
    const Eigen::Vector3d b = cam_from_dst * (s * p);
    EXPECT_NEAR((b - s.scale * a).norm(), 0.0, 1e-9);
  }
  EXPECT_NEAR((s.Inverse() * (s * Eigen::Vector3d(1, 2, 3)) - Eigen::Vector3d(1, 2, 3)).norm(), 0.0, 1e-12);
}

}  // namespace
}  // namespace dnd

namespace dnd {
namespace {

TEST(MetricAlignment, PoseRansacHandlesACollinearWalkAndOutliers) {
  const Sim3d truth = KnownSim3();
  std::vector<Rigid3d> metric, colmap;
  for (int i = 0; i < 12; ++i) {
    // Centres on a straight line: centres alone cannot fix the roll about it.
    const Eigen::Vector3d c(0.3 * i, 0.1 * i, 1.5);
    const Eigen::Quaterniond r(Eigen::AngleAxisd(0.2 * i, Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(1.6, Eigen::Vector3d::UnitX()));
    const Rigid3d cam_from_metric(r, -(r * c));
    metric.push_back(cam_from_metric);
    // The same camera in a frame where metric = truth * colmap.
    const Sim3d colmap_from_metric = truth.Inverse();
    Rigid3d cam_from_colmap = colmap_from_metric.TransformPose(cam_from_metric);
    if (i == 4) cam_from_colmap.translation += Eigen::Vector3d(0.5, 0.0, 0.0);  // an outlier
    colmap.push_back(cam_from_colmap);
  }
  const Sim3RansacResult r = EstimateSim3FromPosesRansac(colmap, metric);
  ASSERT_TRUE(r.success) << r.reason;
  EXPECT_EQ(r.num_inliers, 11);
  EXPECT_FALSE(r.inliers[4]);
  EXPECT_NEAR(r.sim3.scale, truth.scale, 1e-9);
  EXPECT_LT(r.sim3.rotation.angularDistance(truth.rotation), 1e-9);
  for (int i = 0; i < 12; ++i) {
    if (i == 4) continue;
    const Rigid3d aligned = r.sim3.TransformPose(colmap[i]);
    EXPECT_LT(CenterErrorM(aligned, metric[i]), 1e-9);
    EXPECT_LT(RotationErrorDeg(aligned, metric[i]), 1e-6);
  }
}

}  // namespace
}  // namespace dnd
