#include "query/eval_pose.h"

#include <gtest/gtest.h>

#include <fstream>

#include "core/error.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

Kapture GtWithQueries(int n) {
  Kapture k;
  k.sensors["cam0"] = {"cam0", "", "camera", Camera::Pinhole(10, 10, 5, 5, 4.5, 4.5)};
  for (int i = 0; i < n; ++i) {
    k.records_camera.push_back({100 + i, "cam0", "q" + std::to_string(i) + ".jpg"});
    k.trajectories[{100 + i, "cam0"}] =
        Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.1 * i, Eigen::Vector3d::UnitY())), Eigen::Vector3d(i, 0, 1));
  }
  return k;
}

// Moves the camera centre by dt metres along x and rotates by dr degrees about z.
Rigid3d Perturb(const Rigid3d& cam_from_world, double dt, double dr) {
  Rigid3d world_from_cam = cam_from_world.Inverse();
  world_from_cam.translation += Eigen::Vector3d(dt, 0, 0);
  world_from_cam.rotation = world_from_cam.rotation *
                            Eigen::Quaterniond(Eigen::AngleAxisd(dr * M_PI / 180, Eigen::Vector3d::UnitZ()));
  return world_from_cam.Inverse();
}

TEST(EvalPose, KnownPerturbationGivesKnownErrorsAndRecalls) {
  const Kapture gt = GtWithQueries(5);
  Trajectories est;
  const double dts[4] = {0.05, 0.2, 0.5, 2.0};
  const double drs[4] = {0.5, 1.5, 4.0, 0.1};
  for (int i = 0; i < 4; ++i) {  // query 4 is missing: not registered
    est[{100 + i, "cam0"}] = Perturb(gt.trajectories.at({100 + i, "cam0"}), dts[i], drs[i]);
  }
  est[{999, "cam0"}] = Rigid3d();  // matches no query
  const PoseEvalResult r = EvaluatePoses(gt, est);
  EXPECT_EQ(r.queries, 5);
  EXPECT_EQ(r.registered, 4);
  EXPECT_EQ(r.unknown_estimates, 1);
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(r.rows[i].t_m, dts[i], 1e-9);
    EXPECT_NEAR(r.rows[i].r_deg, drs[i], 1e-7);
  }
  EXPECT_FALSE(r.rows[4].registered);
  ASSERT_TRUE(r.median_t_m.has_value());
  EXPECT_NEAR(*r.median_t_m, (0.2 + 0.5) / 2, 1e-9);
  EXPECT_NEAR(*r.median_r_deg, (0.5 + 1.5) / 2, 1e-7);
  EXPECT_NEAR(r.recall_01m_1deg, 1.0 / 5, 1e-12);   // query 0
  EXPECT_NEAR(r.recall_025m_2deg, 2.0 / 5, 1e-12);  // 0, 1
  EXPECT_NEAR(r.recall_1m_5deg, 3.0 / 5, 1e-12);    // 0, 1, 2 (3 is 2 m off)
  const auto j = r.ToJson();
  EXPECT_EQ(j["queries"], 5);
  EXPECT_EQ(j["registered"], 4);
  EXPECT_NEAR(j["recall"]["0.25m_2deg"].get<double>(), 0.4, 1e-12);
  EXPECT_TRUE(j["recall"].contains("0.1m_1deg"));
  EXPECT_TRUE(j["recall"].contains("1m_5deg"));
}

TEST(EvalPose, ExactEstimateHasZeroErrorAndNoEstimateNullMedians) {
  const Kapture gt = GtWithQueries(3);
  const PoseEvalResult exact = EvaluatePoses(gt, gt.trajectories);
  EXPECT_EQ(exact.registered, 3);
  EXPECT_NEAR(*exact.median_t_m, 0, 1e-12);
  EXPECT_NEAR(*exact.median_r_deg, 0, 1e-6);
  EXPECT_EQ(exact.recall_01m_1deg, 1.0);
  const PoseEvalResult none = EvaluatePoses(gt, {});
  EXPECT_EQ(none.registered, 0);
  EXPECT_TRUE(none.ToJson()["median_t_m"].is_null());
  EXPECT_EQ(none.recall_1m_5deg, 0.0);
}

}  // namespace
}  // namespace dnd
