// --source depth on real RGB-D data (TUM fr1 dev frames, ../shared; skipped when
// absent): the sparse prior of the map at the query frames' GT poses must agree
// with their Kinect depth (issue: AbsRel <= 0.05).
#include <cstdio>

#include <gtest/gtest.h>

#include "core/depth_io.h"
#include "datasets/kapture.h"
#include "datasets/tum_import.h"
#include "mapping/build_map.h"
#include "tests/mapping/mini_scene.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

TEST(TumMap, DepthSourcePriorAgreesWithKinectDepth) {
  const fs::path data = test::SharedDataDir();
  DND_REQUIRE_SHARED_DATA(data);
  const fs::path tum = data / "tum_fr1_rpy_dev";
  if (!fs::exists(tum / "groundtruth.txt")) GTEST_SKIP() << tum << " is absent";
  const fs::path base = test::MakeTempDir("tum_map");
  TumImportOptions import;
  import.query_every = 5;
  ImportTum(tum, base / "ds", import);

  MapBuildOptions o;
  o.progress = false;
  MapBuildReport report;
  const MapBundle map = BuildMap(base / "ds" / "mapping", o, &report);
  std::printf("%s", report.Summary().c_str());
  EXPECT_EQ(report.source, "depth");
  EXPECT_EQ(report.images_registered, 95);
  EXPECT_GT(map.points.size(), 5000u);

  const Kapture gt = ReadKapture(base / "ds" / "query_gt");
  const auto points = test::PointsOf(map);
  double weighted = 0;
  int64_t pixels = 0, gt_pixels = 0;
  int frames = 0;
  for (const KaptureRecord& r : gt.records_camera) {
    const auto pose = gt.CamFromWorld(r);
    const KaptureRecord* d = gt.DepthRecordFor(r);
    ASSERT_TRUE(pose && d) << r.path;
    const Camera& camera = gt.Sensor(r.sensor_id).camera;
    const cv::Mat kinect = ReadKaptureDepth(RecordPath(base / "ds" / "query_gt", *d).string(), camera.width,
                                            camera.height);
    const auto a = test::CompareDepth(test::ProjectPoints(points, camera, *pose), kinect);
    weighted += a.abs_rel * a.pixels;
    pixels += a.pixels;
    gt_pixels += cv::countNonZero(kinect > 0.1f);
    ++frames;
  }
  ASSERT_EQ(frames, 24);
  const double abs_rel = weighted / std::max<int64_t>(1, pixels);
  std::printf("TUM --source depth: %zu points, prior AbsRel %.4f on %d query frames, %lld pixels (%.4f of Kinect "
              "pixels)\n",
              map.points.size(), abs_rel, frames, static_cast<long long>(pixels),
              static_cast<double>(pixels) / std::max<int64_t>(1, gt_pixels));
  EXPECT_LE(abs_rel, 0.05);
}

}  // namespace
}  // namespace dnd
