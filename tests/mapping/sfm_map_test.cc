// --source sfm through COLMAP 3.8 (CPU) on a small analytic scene: known poses
// (point_triangulator, distorted camera undistorted at the boundary), unknown poses
// (mapper + similarity alignment to the known centres), and COLMAP failures.
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <fstream>

#include <gtest/gtest.h>

#include "core/error.h"
#include "mapping/build_map.h"
#include "tests/mapping/mini_scene.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

bool ColmapAvailable() { return test::RunCommand("QT_QPA_PLATFORM=offscreen colmap help > /dev/null 2>&1") == 0; }

#define REQUIRE_COLMAP()                                                          \
  do {                                                                            \
    if (!ColmapAvailable()) GTEST_SKIP() << "colmap is not installed; skipping"; \
  } while (0)

MapBuildOptions SfmOptions() {
  MapBuildOptions o;
  o.source = MapSource::kSfm;
  o.progress = false;
  o.features.max_features = 1500;
  o.threads = 2;
  return o;
}

TEST(SfmMap, KnownPosesTriangulateMetricPoints) {
  REQUIRE_COLMAP();
  const fs::path root = test::MakeTempDir("sfm_map") / "mapping";
  const Camera camera = test::MiniCamera(/*distorted=*/true);
  test::WriteMiniKapture(root, camera, test::MiniMappingPoses(8), /*with_depth=*/false);
  MapBuildReport report;
  const MapBundle map = BuildMap(root, SfmOptions(), &report);
  std::printf("%s", report.Summary().c_str());
  EXPECT_EQ(report.source, "sfm");
  EXPECT_EQ(report.poses, "known");
  EXPECT_EQ(report.images_registered, 8);
  EXPECT_GT(map.points.size(), 500u);
  EXPECT_GE(report.mean_track_length, 2.0);
  EXPECT_LT(report.mean_reprojection_error_px, 1.5);
  // The bundle keeps dnd's camera (distorted), keypoints and poses.
  EXPECT_EQ(map.cameras.at("cam0").model, CameraModel::kOpenCV);
  const auto poses = test::MiniMappingPoses(8);
  for (size_t i = 0; i < map.images.size(); ++i) EXPECT_LT(CenterErrorM(map.images[i].cam_from_world, poses[i]), 1e-9);
  // Points lie on the true surfaces: depth along each observing ray matches GT.
  std::vector<double> rel;
  for (size_t i = 0; i < map.images.size(); ++i) {
    cv::Mat bgr, gt;
    test::RenderMini(camera, map.images[i].cam_from_world, &bgr, &gt);
    const MapImage& im = map.images[i];
    for (size_t k = 0; k < im.keypoints.size(); ++k) {
      if (im.point_ids[k] < 0) continue;
      const Eigen::Vector3d pc = im.cam_from_world * map.points[im.point_ids[k]].point_in_world.cast<double>();
      const float g = gt.at<float>(static_cast<int>(std::lround(im.keypoints[k].pt.y)),
                                   static_cast<int>(std::lround(im.keypoints[k].pt.x)));
      if (g > 0) rel.push_back(std::abs(pc.z() - g) / g);
    }
  }
  ASSERT_FALSE(rel.empty());
  std::sort(rel.begin(), rel.end());
  std::printf("SfM point depth error along observing rays: median %.4f, 90%% %.4f (relative)\n", rel[rel.size() / 2],
              rel[rel.size() * 9 / 10]);
  EXPECT_LT(rel[rel.size() / 2], 0.01);
  // The sparse prior at held-out poses.
  double weighted = 0;
  int pixels = 0;
  for (const Rigid3d& pose : test::MiniQueryPoses(3)) {
    cv::Mat bgr, gt;
    test::RenderMini(camera, pose, &bgr, &gt);
    const auto a = test::CompareDepth(test::ProjectPoints(test::PointsOf(map), camera, pose), gt);
    weighted += a.abs_rel * a.pixels;
    pixels += a.pixels;
  }
  std::printf("SfM prior AbsRel %.4f over %d pixels\n", weighted / std::max(1, pixels), pixels);
  EXPECT_LE(weighted / std::max(1, pixels), 0.02);
}

TEST(SfmMap, UnknownPosesAreAlignedToTheKnownCentres) {
  REQUIRE_COLMAP();
  const fs::path root = test::MakeTempDir("sfm_map") / "mapping";
  const Camera camera = test::MiniCamera(false);
  const auto poses = test::MiniMappingPoses(10);
  test::WriteMiniKapture(root, camera, poses, false);
  MapBuildOptions o = SfmOptions();
  o.poses = MapPoses::kUnknown;
  o.threads = 1;  // COLMAP's mapper is only deterministic single-threaded
  o.pairs.sequential_overlap = 3;
  // Sequential pairs only. Every pair of this walk verifies as PLANAR_OR_PANORAMIC
  // (25 cm steps in front of metres-deep walls), so COLMAP may initialise from a
  // homography; the wide retrieval pairs (e.g. images 2-7) made it start from such a
  // pair and settle, at 0.1 px reprojection error, on a model whose images 3..9 turn
  // 3.5 deg per step instead of 7 (GT), depending on a handful of verified matches.
  // Neighbouring pairs give the right model (7.0 deg steps) every time.
  o.pairs.retrieval_neighbors = 0;
  o.pairs.exhaustive_up_to = 0;  // not all 45 pairs either
  o.features.max_features = 1000;
  MapBuildReport report;
  const MapBundle map = BuildMap(root, o, &report);
  std::printf("%s", report.Summary().c_str());
  EXPECT_EQ(report.poses, "unknown");
  ASSERT_TRUE(report.alignment_rms_m.has_value());
  EXPECT_GE(map.images.size(), 9u);
  double worst = 0;
  for (const MapImage& im : map.images) {
    const int index = std::stoi(fs::path(im.name).stem().string());
    worst = std::max(worst, CenterErrorM(im.cam_from_world, poses[index]));
    EXPECT_LT(RotationErrorDeg(im.cam_from_world, poses[index]), 0.5);
  }
  std::printf("unknown poses: worst camera centre error after alignment %.4f m\n", worst);
  EXPECT_LT(worst, 0.02);
}

// With the wide retrieval pairs COLMAP's mapper often settles on a wrong model of this
// walk (see above). Whichever model it builds, BuildMap must never return a map that
// is wrong away from a few cameras: it is either accurate or an InputError that says so.
TEST(SfmMap, UnknownPosesNeverReturnAWrongModel) {
  REQUIRE_COLMAP();
  const fs::path root = test::MakeTempDir("sfm_map") / "mapping";
  const auto poses = test::MiniMappingPoses(10);
  test::WriteMiniKapture(root, test::MiniCamera(false), poses, false);
  MapBuildOptions o = SfmOptions();
  o.poses = MapPoses::kUnknown;
  o.threads = 1;
  o.pairs.sequential_overlap = 3;
  o.pairs.retrieval_neighbors = 2;
  o.pairs.exhaustive_up_to = 0;  // the selected pairs, not all 45
  o.features.max_features = 1000;
  try {
    const MapBundle map = BuildMap(root, o);
    std::printf("the mapper found the right model this time\n");
    // Right = every camera within the alignment's own inlier tolerance (5 cm, and well
    // within its 2 deg): the wrong models of this walk are tens of centimetres off. The
    // 2 cm accuracy target is the sequential-pairs test's above; with the wide pairs a
    // model accepted here once had one camera 2.6 cm off.
    const MapBuildOptions defaults;
    for (const MapImage& im : map.images) {
      const int index = std::stoi(fs::path(im.name).stem().string());
      EXPECT_LT(CenterErrorM(im.cam_from_world, poses[index]), defaults.alignment.max_error_m) << im.name;
      EXPECT_LT(RotationErrorDeg(im.cam_from_world, poses[index]), 0.5) << im.name;
    }
  } catch (const InputError& e) {
    std::printf("refused: %s\n", e.what());
    EXPECT_NE(std::string(e.what()).find("disagrees with the known camera positions"), std::string::npos)
        << e.what();
  }
}

TEST(SfmMap, ColmapFailureIsAnInputErrorWithItsLog) {
  const fs::path base = test::MakeTempDir("sfm_map");
  const fs::path root = base / "mapping";
  test::WriteMiniKapture(root, test::MiniCamera(false), test::MiniMappingPoses(3), false);
  MapBuildOptions o = SfmOptions();
  o.features.max_features = 200;
  o.colmap.binary = "/nonexistent/colmap";
  try {
    BuildMap(root, o);
    FAIL() << "ran without COLMAP";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("COLMAP"), std::string::npos) << e.what();
  }
  // A COLMAP that runs but fails: its log tail is quoted.
  const fs::path fake = base / "fake_colmap.sh";
  {
    std::ofstream out(fake);
    out << "#!/bin/sh\necho \"F1214 fake colmap: Check failed: database is corrupt\"\nexit 1\n";
  }
  fs::permissions(fake, fs::perms::owner_all);
  o.colmap.binary = fake.string();
  try {
    BuildMap(root, o);
    FAIL() << "a failing COLMAP went unnoticed";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("database is corrupt"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("exited with status 1"), std::string::npos) << e.what();
  }
  // The temporary workspace is cleaned up after the failure.
  for (const auto& e : fs::directory_iterator(fs::temp_directory_path()))
    EXPECT_EQ(e.path().filename().string().rfind("dnd_colmap_" + std::to_string(::getpid()) + "_", 0),
              std::string::npos)
        << e.path();
}

}  // namespace
}  // namespace dnd
