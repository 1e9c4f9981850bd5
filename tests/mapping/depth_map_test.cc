// --source depth on a synthetic scene with exact depth: the lifted map must
// reproduce the GT depth at held-out poses, have tracks, and keep the
// keypoint -> point structure consistent.
#include <algorithm>
#include <cstdio>

#include <gtest/gtest.h>

#include "core/depth_io.h"
#include "core/error.h"
#include "datasets/kapture.h"
#include "mapping/build_map.h"
#include "tests/mapping/mini_scene.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

MapBuildOptions QuietOptions() {
  MapBuildOptions o;
  o.progress = false;
  o.features.max_features = 1500;
  return o;
}

void CheckAgainstGroundTruth(const MapBundle& map, const Camera& camera, double max_abs_rel) {
  const auto points = test::PointsOf(map);
  int total_pixels = 0;
  double weighted = 0;
  for (const Rigid3d& pose : test::MiniQueryPoses(5)) {
    cv::Mat bgr, gt;
    test::RenderMini(camera, pose, &bgr, &gt);
    const test::DepthAgreement a = test::CompareDepth(test::ProjectPoints(points, camera, pose), gt);
    EXPECT_GT(a.pixels, 100);
    weighted += a.abs_rel * a.pixels;
    total_pixels += a.pixels;
  }
  const double abs_rel = weighted / std::max(1, total_pixels);
  ::testing::Test::RecordProperty("prior_abs_rel", std::to_string(abs_rel));
  std::printf("prior AbsRel %.4f over %d pixels\n", abs_rel, total_pixels);
  EXPECT_LE(abs_rel, max_abs_rel);
}

void CheckStructure(const MapBundle& map) {
  std::vector<int> seen(map.points.size(), 0);
  std::vector<double> residuals;
  for (const MapImage& im : map.images) {
    ASSERT_EQ(im.point_ids.size(), im.keypoints.size());
    ASSERT_EQ(im.descriptors.rows, static_cast<int>(im.keypoints.size()));
    const Camera& cam = map.cameras.at(im.camera_id);
    for (size_t k = 0; k < im.keypoints.size(); ++k) {
      const int32_t id = im.point_ids[k];
      if (id < 0) continue;
      ASSERT_LT(id, static_cast<int32_t>(map.points.size()));
      ++seen[id];
      const Eigen::Vector3d pc = im.cam_from_world * map.points[id].point_in_world.cast<double>();
      ASSERT_GT(pc.z(), 0);
      const Eigen::Vector2d uv = cam.ImgFromCam(pc);
      residuals.push_back((uv - Eigen::Vector2d(im.keypoints[k].pt.x, im.keypoints[k].pt.y)).norm());
    }
  }
  // Observations reproject onto their keypoints (a track averages a few lifted
  // points, so a residual is a fraction of the matching radius).
  ASSERT_FALSE(residuals.empty());
  std::sort(residuals.begin(), residuals.end());
  const double median = residuals[residuals.size() / 2], p95 = residuals[residuals.size() * 95 / 100];
  std::printf("observation residuals: median %.3f px, 95%% %.3f px, max %.3f px over %zu\n", median, p95,
              residuals.back(), residuals.size());
  EXPECT_LT(median, 0.5);
  EXPECT_LT(p95, 2.5);
  for (size_t i = 0; i < map.points.size(); ++i) EXPECT_EQ(seen[i], static_cast<int>(map.points[i].track_length));
}

TEST(DepthMap, LiftedMapReproducesGroundTruthDepth) {
  const fs::path root = test::MakeTempDir("depth_map") / "mapping";
  const Camera camera = test::MiniCamera(false);
  test::WriteMiniKapture(root, camera, test::MiniMappingPoses(10), /*with_depth=*/true);
  MapBuildReport report;
  const MapBundle map = BuildMap(root, QuietOptions(), &report);
  EXPECT_EQ(report.source, "depth");  // auto: the kapture has depth
  EXPECT_EQ(report.poses, "known");
  EXPECT_EQ(report.images_registered, 10);
  EXPECT_GT(map.points.size(), 1000u);
  EXPECT_GT(report.mean_track_length, 1.5);  // views were merged into tracks
  EXPECT_LT(report.mean_reprojection_error_px, 1.0);
  CheckStructure(map);
  CheckAgainstGroundTruth(map, camera, 0.02);
  // The floor z = 0 is found from the cameras' up direction.
  ASSERT_TRUE(map.floor_in_world) << report.Summary();
  EXPECT_GT(map.floor_in_world->normal().z(), 0.99);
  EXPECT_NEAR(map.floor_in_world->offset(), 0.0, 0.02);
  // So is the ceiling z = 3, facing down: -z + 3 = 0.
  ASSERT_TRUE(map.ceiling_in_world) << report.Summary();
  EXPECT_LT(map.ceiling_in_world->normal().z(), -0.99);
  EXPECT_NEAR(map.ceiling_in_world->offset(), 3.0, 0.02);
  // It survives the bundle round trip.
  const fs::path out = root.parent_path() / "map";
  map.Save(out);
  const MapBundle loaded = MapBundle::Load(out);
  EXPECT_EQ(loaded.points.size(), map.points.size());
  EXPECT_EQ(loaded.info["source"], "depth");
  ASSERT_TRUE(loaded.floor_in_world);
  EXPECT_EQ(loaded.floor_in_world->normal(), map.floor_in_world->normal());
  ASSERT_TRUE(loaded.ceiling_in_world);
  EXPECT_EQ(loaded.ceiling_in_world->offset(), map.ceiling_in_world->offset());
  // Built with the doubled first octave (the default), and the bundle says so.
  FeatureOptions recorded;
  ASSERT_TRUE(RecordedOctaves(loaded, &recorded));
  EXPECT_EQ(recorded.first_octave, -1);
}

TEST(DepthMap, DistortedCameraGoesThroughTheModel) {
  const fs::path root = test::MakeTempDir("depth_map") / "mapping";
  const Camera camera = test::MiniCamera(true);
  test::WriteMiniKapture(root, camera, test::MiniMappingPoses(6), true);
  const MapBundle map = BuildMap(root, QuietOptions());
  EXPECT_EQ(map.cameras.at("cam0").model, CameraModel::kOpenCV);
  CheckStructure(map);
  CheckAgainstGroundTruth(map, camera, 0.02);
}

TEST(DepthMap, BadInputIsAnInputError) {
  const fs::path base = test::MakeTempDir("depth_map");
  // Empty folder.
  fs::create_directories(base / "empty");
  EXPECT_THROW(BuildMap(base / "empty", QuietOptions()), InputError);
  EXPECT_THROW(BuildMap(base / "absent", QuietOptions()), InputError);
  // An image listed but missing on disk: the error names it.
  const fs::path root = base / "mapping";
  test::WriteMiniKapture(root, test::MiniCamera(false), test::MiniMappingPoses(3), true);
  fs::remove(RecordsDataDir(root) / "cam0/0001.png");
  try {
    BuildMap(root, QuietOptions());
    FAIL() << "built a map with a missing image";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("cam0/0001.png"), std::string::npos) << e.what();
  }
  // --source depth without depth records; --dense without depth.
  const fs::path nodepth = base / "nodepth";
  test::WriteMiniKapture(nodepth, test::MiniCamera(false), test::MiniMappingPoses(3), false);
  MapBuildOptions o = QuietOptions();
  o.source = MapSource::kDepth;
  EXPECT_THROW(BuildMap(nodepth, o), InputError);
  // No trajectories: no metric reference for any source.
  const fs::path noposes = base / "noposes";
  test::WriteMiniKapture(noposes, test::MiniCamera(false), test::MiniMappingPoses(3), false, /*with_poses=*/false);
  MapBuildOptions u = QuietOptions();
  u.poses = MapPoses::kUnknown;
  try {
    BuildMap(noposes, u);
    FAIL() << "an unknown-pose map without a metric reference was built";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("metric reference"), std::string::npos) << e.what();
  }
}

TEST(DepthMap, CommandLineFailureLeavesNoBundle) {
  const fs::path dnd = test::DndBinary();
  if (!fs::exists(dnd)) GTEST_SKIP() << "dnd binary not built";
  const fs::path base = test::MakeTempDir("depth_map_cli");
  fs::create_directories(base / "empty");
  std::string output;
  const int rc = test::RunCommand(dnd.string() + " map --input " + (base / "empty").string() + " --out " +
                                      (base / "map").string(),
                                  &output);
  EXPECT_NE(rc, 0) << output;
  EXPECT_FALSE(fs::exists(base / "map"));
  int entries = 0;
  for (const auto& e : fs::directory_iterator(base)) {
    (void)e;
    ++entries;
  }
  EXPECT_EQ(entries, 1) << "something besides the input was left behind";
}

}  // namespace
}  // namespace dnd

namespace dnd {
namespace {

// Coverage and AbsRel of a cloud's projection at the held-out poses.
test::DepthAgreement DenseAgreement(const std::vector<Eigen::Vector3f>& pts, const Camera& camera, int* gt_pixels) {
  double weighted = 0;
  test::DepthAgreement all;
  *gt_pixels = 0;
  for (const Rigid3d& pose : test::MiniQueryPoses(3)) {
    cv::Mat bgr, gt;
    test::RenderMini(camera, pose, &bgr, &gt);
    const auto a = test::CompareDepth(test::ProjectPoints(pts, camera, pose, 0.01), gt);
    weighted += a.abs_rel * a.pixels;
    all.pixels += a.pixels;
    *gt_pixels += cv::countNonZero(gt > 0.1f);
  }
  all.abs_rel = weighted / std::max(1, all.pixels);
  return all;
}

TEST(DepthMap, DenseFusionAndMvsAddDenseClouds) {
  const fs::path root = test::MakeTempDir("depth_map") / "mapping";
  const Camera camera = test::MiniCamera(false);
  test::WriteMiniKapture(root, camera, test::MiniMappingPoses(6), true);
  MapBuildOptions o = QuietOptions();
  o.dense = true;
  MapBuildReport report;
  const MapBundle fused = BuildMap(root, o, &report);
  ASSERT_FALSE(fused.dense.empty());
  int gt_pixels = 0;
  const auto sparse = DenseAgreement(test::PointsOf(fused), camera, &gt_pixels);
  std::vector<Eigen::Vector3f> dense_pts;
  for (const DensePoint& p : fused.dense) dense_pts.push_back(p.point_in_world);
  const auto dense = DenseAgreement(dense_pts, camera, &gt_pixels);
  std::printf("--dense: %zu dense points; coverage %.3f (sparse %.3f), AbsRel %.4f (sparse %.4f)\n",
              fused.dense.size(), static_cast<double>(dense.pixels) / gt_pixels,
              static_cast<double>(sparse.pixels) / gt_pixels, dense.abs_rel, sparse.abs_rel);
  EXPECT_GE(dense.pixels, 3 * sparse.pixels);
  EXPECT_LE(dense.abs_rel, 0.02);

  o.dense = false;
  o.mvs = true;
  o.mvs_options.max_image_size = 240;  // keeps the test short; 320 x 240 views at 3/4 scale
  const MapBundle mvs = BuildMap(root, o, &report);
  ASSERT_FALSE(mvs.dense.empty()) << report.Summary();
  dense_pts.clear();
  for (const DensePoint& p : mvs.dense) dense_pts.push_back(p.point_in_world);
  const auto m = DenseAgreement(dense_pts, camera, &gt_pixels);
  std::printf("--mvs: %zu dense points; coverage %.3f (sparse %.3f), AbsRel %.4f\n", mvs.dense.size(),
              static_cast<double>(m.pixels) / gt_pixels, static_cast<double>(sparse.pixels) / gt_pixels, m.abs_rel);
  EXPECT_GE(m.pixels, 3 * sparse.pixels);
  EXPECT_LE(m.abs_rel, 0.03);

  // MVS points carry the map images that see them (the depth prior's visibility
  // tests read them); sensor depth fusion records none.
  for (const DensePoint& p : fused.dense) EXPECT_TRUE(p.views.empty());
  size_t without_views = 0, outside = 0;
  for (const DensePoint& p : mvs.dense) {
    without_views += p.views.empty();
    EXPECT_TRUE(std::is_sorted(p.views.begin(), p.views.end()));
    for (uint32_t k : p.views) {
      ASSERT_LT(k, mvs.images.size());
      const MapImage& image = mvs.images[k];
      const Camera& cam = mvs.cameras.at(image.camera_id);
      const Eigen::Vector3d point_in_cam = image.cam_from_world * p.point_in_world.cast<double>();
      const Eigen::Vector2d pixel = cam.ImgFromCam(point_in_cam);
      outside += !(point_in_cam.z() > 0 && pixel.x() > -1 && pixel.y() > -1 && pixel.x() < cam.width &&
                   pixel.y() < cam.height);
    }
  }
  EXPECT_EQ(without_views, 0u);
  EXPECT_EQ(outside, 0u);
}

// People who walked through the mapping run: their pixels (the recording's masks)
// stay out of the --dense cloud, the keypoints keep their depth (the sparse map
// and so localisation are as without masks), and a frame without a mask is used
// whole.
TEST(DepthMap, PersonMasksKeepPeopleOutOfTheDenseCloudOnly) {
  const fs::path root = test::MakeTempDir("depth_map_masks") / "mapping";
  const Camera camera = test::MiniCamera(false);
  test::WriteMiniKapture(root, camera, test::MiniMappingPoses(6), true);
  MapBuildOptions o = QuietOptions();
  o.dense = true;
  const MapBundle unmasked = BuildMap(root, o);
  ASSERT_FALSE(unmasked.dense.empty());

  // Every pixel of every frame marked as a person.
  const Kapture kapture = ReadKapture(root);
  const cv::Mat everyone(camera.height, camera.width, CV_16U, cv::Scalar(1));
  for (const KaptureRecord& r : kapture.records_camera) WriteMask16(MaskPath(root, r.path).string(), everyone);
  const MapBundle masked = BuildMap(root, o);
  EXPECT_TRUE(masked.dense.empty()) << masked.dense.size() << " dense points from masked pixels";
  EXPECT_EQ(masked.points.size(), unmasked.points.size());

  // Two frames without their mask files (fusion keeps what two views agree on):
  // only their depth is fused.
  fs::remove(MaskPath(root, kapture.records_camera[0].path));
  fs::remove(MaskPath(root, kapture.records_camera[1].path));
  const MapBundle two_frames = BuildMap(root, o);
  EXPECT_GT(two_frames.dense.size(), 0u);
  EXPECT_LT(two_frames.dense.size(), unmasked.dense.size());

  // Switched off, the masks are ignored.
  o.person_masks = false;
  EXPECT_EQ(BuildMap(root, o).dense.size(), unmasked.dense.size());
}

}  // namespace
}  // namespace dnd
