// AdjustWithPositionPriors on a synthetic loop: cameras on a circle looking at the
// walls and shelves of a room, poses and points perturbed (degrees, decimetres), known centres as
// priors; the adjustment must bring poses and points back and drop a gross outlier.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>
#include <random>

#include <gtest/gtest.h>

#include "core/error.h"
#include "mapping/prior_bundle_adjustment.h"

namespace dnd {
namespace {

struct Scene {
  ColmapModel model;      // perturbed
  std::map<uint32_t, Rigid3d> true_poses;
  std::map<uint64_t, Eigen::Vector3d> true_points;
};

Rigid3d LookingOutward(double angle, double radius) {
  // Camera at radius on a circle (z = 1.1), optical axis pointing away from the centre.
  const Eigen::Vector3d c(radius * std::cos(angle), radius * std::sin(angle), 1.1);
  const Eigen::Vector3d z(std::cos(angle), std::sin(angle), 0.0);
  const Eigen::Vector3d y(0, 0, -1);
  const Eigen::Vector3d x = y.cross(z);
  Eigen::Matrix3d r;
  r.row(0) = x;
  r.row(1) = y;
  r.row(2) = z;
  return Rigid3d(Eigen::Quaterniond(r), -(r * c));
}

Scene MakeScene(std::mt19937* rng) {
  Scene s;
  const Camera cam = Camera::Pinhole(320, 240, 256, 256, 159.5, 119.5);
  s.model.cameras[1] = ColmapCamera{1, cam};
  const int n = 24;
  for (int i = 0; i < n; ++i) {
    ColmapImage im;
    im.image_id = i + 1;
    im.camera_id = 1;
    im.name = std::to_string(i);
    im.cam_from_world = LookingOutward(2 * M_PI * i / n, 2.0);
    s.true_poses[im.image_id] = im.cam_from_world;
    s.model.images[im.image_id] = im;
  }
  // Points at 3.5-7 m from the loop's axis (walls, shelves, pillars), z in [0, 2.5]: varied
  // depths (on one cylinder about the loop's axis, a joint turn of the cameras and the
  // cylinder would be nearly free).
  std::uniform_real_distribution<double> ang(0, 2 * M_PI), height(0, 2.5), rad(3.5, 7.0);
  std::normal_distribution<double> pix(0, 0.3);
  for (uint64_t pid = 1; pid <= 1500; ++pid) {
    const double a = ang(*rng);
    const double r = rad(*rng);
    const Eigen::Vector3d x(r * std::cos(a), r * std::sin(a), height(*rng));
    ColmapPoint3D p;
    p.point3D_id = pid;
    p.point_in_world = x;
    for (auto& [id, im] : s.model.images) {
      const Eigen::Vector3d pc = im.cam_from_world.rotation * x + im.cam_from_world.translation;
      if (pc.z() < 0.5) continue;
      const Eigen::Vector2d uv = cam.ImgFromCam(pc);
      if (uv.x() < 0 || uv.y() < 0 || uv.x() > 319 || uv.y() > 239) continue;
      p.track.push_back({id, static_cast<uint32_t>(im.points2D.size())});
      im.points2D.push_back(uv + Eigen::Vector2d(pix(*rng), pix(*rng)));
      im.point3D_ids.push_back(pid);
    }
    if (p.track.size() < 2) {
      for (const ColmapTrackElement& t : p.track) s.model.images[t.image_id].point3D_ids[t.point2D_idx] =
                                                      kColmapInvalidPoint3DId;
      continue;
    }
    s.true_points[pid] = x;
    s.model.points3D[pid] = p;
  }
  return s;
}

TEST(PriorBundleAdjustment, RecoversPerturbedLoopAndDropsAnOutlier) {
  std::mt19937 rng(3);
  Scene s = MakeScene(&rng);
  // Perturb: a bend (the second half of the loop turned by 4 deg about z and shifted
  // 20 cm), plus per-camera noise; points moved 10 cm.
  std::normal_distribution<double> noise(0, 1);
  for (auto& [id, im] : s.model.images) {
    Rigid3d world_from_cam = im.cam_from_world.Inverse();
    if (id > 12) {
      const Eigen::Quaterniond bend(Eigen::AngleAxisd(4 * M_PI / 180, Eigen::Vector3d::UnitZ()));
      world_from_cam = Rigid3d(bend * world_from_cam.rotation,
                               bend * world_from_cam.translation + Eigen::Vector3d(0.2, 0.1, 0));
    }
    const Eigen::Quaterniond jitter(
        Eigen::AngleAxisd(0.01 * noise(rng), Eigen::Vector3d(noise(rng), noise(rng), noise(rng)).normalized()));
    world_from_cam = Rigid3d(jitter * world_from_cam.rotation,
                             world_from_cam.translation + 0.03 * Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
    im.cam_from_world = world_from_cam.Inverse();
  }
  for (auto& [pid, p] : s.model.points3D)
    p.point_in_world += 0.1 * Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
  // A gross outlier observation.
  ColmapPoint3D& victim = s.model.points3D.begin()->second;
  const ColmapTrackElement bad = victim.track.front();
  s.model.images[bad.image_id].points2D[bad.point2D_idx] += Eigen::Vector2d(40, -30);

  std::map<uint32_t, Eigen::Vector3d> known;
  for (const auto& [id, pose] : s.true_poses) known[id] = CameraCenterInWorld(pose);
  const PriorBundleAdjustmentResult r = AdjustWithPositionPriors(&s.model, known);
  std::printf("%s\n", r.Summary().c_str());
  EXPECT_GT(r.initial_rms_prior_m, 0.05);
  EXPECT_LT(r.final_rms_prior_m, 0.005);
  EXPECT_LT(r.final_rms_reprojection_px, 0.5);
  for (const auto& [id, im] : s.model.images) {
    EXPECT_LT((CameraCenterInWorld(im.cam_from_world) - known[id]).norm(), 0.01) << id;
    // The 4 deg bend is undone to a few tenths: 0.25 deg measured, as much as the same
    // adjustment started from the true poses ends off (it fits the 0.3 px noise, 0.42 ->
    // 0.28 px rms; the priors pin the centres, not the orientations, and this scene's
    // short tracks leave yaw weakly determined).
    EXPECT_LT(im.cam_from_world.rotation.angularDistance(s.true_poses[id].rotation) * 180 / M_PI, 0.5) << id;
  }
  std::vector<double> err;
  for (const auto& [pid, p] : s.model.points3D) err.push_back((p.point_in_world - s.true_points[pid]).norm());
  std::sort(err.begin(), err.end());
  std::printf("point error median %.4f m, 90th percentile %.4f m\n", err[err.size() / 2], err[err.size() * 9 / 10]);
  EXPECT_LT(err[err.size() / 2], 0.02);
  // The outlier observation is gone from its point's track and its image.
  const ColmapImage& im = s.model.images[bad.image_id];
  EXPECT_EQ(im.point3D_ids[bad.point2D_idx], kColmapInvalidPoint3DId);
  EXPECT_GE(r.observations_removed, 1);
}

// Known poses that are a little off (a degree in orientation, a few millimetres in
// position, as a lagging or mis-calibrated pose source gives): with each known pose as
// a prior, the adjustment brings the orientations back to what the images say, keeps
// the centres within millimetres and does not turn or scale the map. A camera that
// observes nothing stays where it was (its orientation would otherwise be free).
TEST(PriorBundleAdjustment, PosePriorsCorrectOrientationsThatAreADegreeOff) {
  std::mt19937 rng(5);
  Scene s = MakeScene(&rng);
  std::normal_distribution<double> noise(0, 1);
  std::map<uint32_t, Rigid3d> recorded;
  double before = 0;
  for (auto& [id, im] : s.model.images) {
    const Rigid3d world_from_cam = s.true_poses[id].Inverse();
    const Eigen::Quaterniond off(
        Eigen::AngleAxisd(M_PI / 180.0, Eigen::Vector3d(noise(rng), noise(rng), noise(rng)).normalized()));
    recorded[id] = Rigid3d(off * world_from_cam.rotation,
                           world_from_cam.translation + 0.003 * Eigen::Vector3d(noise(rng), noise(rng), noise(rng)))
                       .Inverse();
    im.cam_from_world = recorded[id];
    before = std::max(before, recorded[id].rotation.angularDistance(s.true_poses[id].rotation));
  }
  ColmapImage lonely;
  lonely.image_id = 99;
  lonely.camera_id = 1;
  lonely.cam_from_world = s.true_poses[1];
  s.model.images[99] = lonely;
  recorded[99] = lonely.cam_from_world;

  PriorBundleAdjustmentOptions options;
  options.position_sigma_m = 0.002;
  options.orientation_sigma_deg = 1.0;
  const PriorBundleAdjustmentResult r = AdjustWithPosePriors(&s.model, recorded, options);
  std::printf("%s\n", r.Summary().c_str());
  EXPECT_NEAR(before * 180 / M_PI, 1.0, 1e-6);
  EXPECT_TRUE(r.converged);
  EXPECT_LT(r.final_rms_reprojection_px, 0.5);
  EXPECT_GT(r.initial_rms_reprojection_px, 2.0);
  for (const auto& [id, im] : s.model.images) {
    if (id == 99) continue;
    EXPECT_LT(im.cam_from_world.rotation.angularDistance(s.true_poses[id].rotation) * 180 / M_PI, 0.3) << id;
    EXPECT_LT((CameraCenterInWorld(im.cam_from_world) - CameraCenterInWorld(s.true_poses[id])).norm(), 0.01) << id;
  }
  const Rigid3d& unchanged = s.model.images[99].cam_from_world;
  EXPECT_LT(unchanged.rotation.angularDistance(lonely.cam_from_world.rotation), 1e-12);
  std::vector<double> err;
  for (const auto& [pid, p] : s.model.points3D) err.push_back((p.point_in_world - s.true_points[pid]).norm());
  std::sort(err.begin(), err.end());
  // Points 3.5-7 m away: 2 cm is 0.2-0.3 deg, what the orientations keep of their error.
  std::printf("point error median %.4f m\n", err[err.size() / 2]);
  EXPECT_LT(err[err.size() / 2], 0.03);
}

TEST(PriorBundleAdjustment, RejectsBadOptionsAndDistortedCameras) {
  ColmapModel m;
  PriorBundleAdjustmentOptions o;
  o.position_sigma_m = 0;
  EXPECT_THROW(AdjustWithPositionPriors(&m, {}, o), InputError);
  o = PriorBundleAdjustmentOptions{};
  o.orientation_sigma_deg = 0;
  EXPECT_THROW(AdjustWithPosePriors(&m, {}, o), InputError);
  Camera c = Camera::Pinhole(320, 240, 256, 256, 159.5, 119.5);
  c.model = CameraModel::kOpenCV;
  c.params.resize(8, 0.0);
  m.cameras[1] = ColmapCamera{1, c};
  EXPECT_THROW(AdjustWithPositionPriors(&m, {}), InputError);
}

}  // namespace
}  // namespace dnd
