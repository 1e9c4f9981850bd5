#include "datasets/tum_import.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include <opencv2/imgcodecs.hpp>

#include "core/camera.h"
#include "core/depth_io.h"
#include "core/error.h"
#include "datasets/kapture.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

// A tiny TUM folder: 6 frames at 10 Hz, 16x12 images, depth k*1000/5000 m,
// groundtruth at 20 Hz moving along x.
fs::path MakeTinyTum(bool with_associations) {
  const auto dir = test::MakeTempDir("tum_tiny");
  fs::create_directories(dir / "rgb");
  fs::create_directories(dir / "depth");
  std::ofstream rgb(dir / "rgb.txt"), depth(dir / "depth.txt"), assoc, gt(dir / "groundtruth.txt");
  if (with_associations) assoc.open(dir / "associations.txt");
  rgb << "# color\n";
  depth << "# depth\n";
  for (int i = 0; i < 6; ++i) {
    const std::string t = "100." + std::to_string(i) + "00000";
    const std::string td = "100." + std::to_string(i) + "00100";
    cv::imwrite((dir / "rgb" / (t + ".png")).string(), cv::Mat(12, 16, CV_8UC3, cv::Scalar(i, 2 * i, 3 * i)));
    cv::Mat d(12, 16, CV_16UC1, cv::Scalar(1000 * (i + 1)));
    d.at<uint16_t>(0, 0) = 0;
    cv::imwrite((dir / "depth" / (td + ".png")).string(), d);
    rgb << t << " rgb/" << t << ".png\n";
    depth << td << " depth/" << td << ".png\n";
    if (with_associations) assoc << t << " rgb/" << t << ".png " << td << " depth/" << td << ".png\n";
  }
  gt << "# timestamp tx ty tz qx qy qz qw\n";
  for (int k = 0; k <= 12; ++k) {
    gt << 99.99 + 0.05 * k << " " << 0.05 * k << " 0 0 0 0 0 1\n";
  }
  std::ofstream(dir / "camera.txt") << "PINHOLE 16 12 10 10 7.5 5.5\n";
  return dir;
}

TEST(TumImport, SplitsEveryNthFrameAndInterpolatesPoses) {
  for (bool assoc : {true, false}) {
    const auto in = MakeTinyTum(assoc);
    const auto out = test::MakeTempDir("tum_out") / "ds";
    TumImportOptions options;
    options.query_every = 3;
    const TumImportReport report = ImportTum(in, out, options);
    EXPECT_EQ(report.frames, 6);
    EXPECT_EQ(report.query_frames, 2);  // frames 1 and 4 (i % 3 == 1)
    EXPECT_EQ(report.mapping_frames, 4);

    const Kapture mapping = ReadKapture(out / "mapping");
    const Kapture query = ReadKapture(out / "query");
    const Kapture query_gt = ReadKapture(out / "query_gt");
    ASSERT_EQ(mapping.records_camera.size(), 4u);
    ASSERT_EQ(query.records_camera.size(), 2u);
    EXPECT_EQ(query.records_camera[0].timestamp, 100100000);
    EXPECT_EQ(query.records_camera[0].path, "rgb/100.100000.png");
    // The query side has no poses and no depth; GT has both.
    EXPECT_FALSE(query.HasTrajectories());
    EXPECT_FALSE(query.HasDepth());
    EXPECT_FALSE(fs::exists(out / "query" / "sensors" / "records_data" / "rgb" / "100.100000.depth"));
    EXPECT_EQ(query_gt.trajectories.size(), 2u);
    EXPECT_EQ(query_gt.records_depth.size(), 2u);
    EXPECT_EQ(mapping.trajectories.size(), 4u);
    EXPECT_TRUE(mapping.sensors.count("cam0_depth"));
    // Interpolated camera centre: TUM x(t) = t - 99.99, so frame 0 (t=100.0) at 0.01.
    const auto pose0 = mapping.CamFromWorld(mapping.records_camera[0]);
    ASSERT_TRUE(pose0.has_value());
    EXPECT_NEAR(CameraCenterInWorld(*pose0).x(), 0.01, 1e-9);
    // Depth = png / 5000, 0 stays 0.
    const KaptureRecord* d = query_gt.DepthRecordFor(query_gt.records_camera[1]);  // frame 4
    ASSERT_NE(d, nullptr);
    const cv::Mat depth = ReadKaptureDepth(RecordPath(out / "query_gt", *d).string(), 16, 12);
    EXPECT_FLOAT_EQ(depth.at<float>(5, 5), 1.0f);
    EXPECT_EQ(depth.at<float>(0, 0), 0.f);
    // Images copied byte for byte.
    EXPECT_EQ(fs::file_size(RecordPath(out / "query", query.records_camera[0])),
              fs::file_size(in / "rgb" / "100.100000.png"));
  }
}

TEST(TumImport, BadInputThrowsAndWritesNothing) {
  const auto in = MakeTinyTum(true);
  const auto out = test::MakeTempDir("tum_bad") / "ds";
  TumImportOptions options;
  options.query_every = 2;
  EXPECT_THROW(ImportTum(in / "absent", out, options), InputError);
  // Malformed groundtruth line.
  std::ofstream(in / "groundtruth.txt", std::ios::app) << "101.0 1 2 3 0 0\n";
  try {
    ImportTum(in, out, options);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("groundtruth.txt:15"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(out));
  // Depth of the wrong size: fails after the staging folder exists; nothing left.
  const auto in2 = MakeTinyTum(true);
  for (const auto& entry : fs::directory_iterator(in2 / "depth")) {
    cv::imwrite(entry.path().string(), cv::Mat(6, 8, CV_16UC1, cv::Scalar(1)));
    break;
  }
  EXPECT_THROW(ImportTum(in2, out, options), InputError);
  EXPECT_FALSE(fs::exists(out));
  EXPECT_TRUE(fs::is_empty(out.parent_path()));
  // Unknown camera model.
  std::ofstream(in2 / "camera.txt") << "FISHEYE 16 12 10 10 7.5 5.5\n";
  EXPECT_THROW(ImportTum(in2, out, options), InputError);
  options.query_every = -1;
  EXPECT_THROW(ImportTum(in, out, options), InputError);
  options.query_every = 2;
  options.masks_dir = in / "no_such_masks";
  EXPECT_THROW(ImportTum(in, out, options), InputError);
}

TEST(TumImport, EveryFrameAQueryWithItsMasks) {
  const auto in = MakeTinyTum(true);
  // Masks for frames 1 and 3 only, in the <masks>/<rgb path as .png> layout.
  fs::create_directories(in / "masks" / "rgb");
  cv::Mat mask = cv::Mat::zeros(12, 16, CV_16UC1);
  mask(cv::Rect(2, 3, 4, 5)).setTo(2);
  cv::imwrite((in / "masks" / "rgb" / "100.100000.png").string(), mask);
  cv::imwrite((in / "masks" / "rgb" / "100.300000.png").string(), mask);
  const auto out = test::MakeTempDir("tum_all_queries") / "ds";
  TumImportOptions options;
  options.query_every = 1;
  options.masks_dir = in / "masks";
  const TumImportReport report = ImportTum(in, out, options);
  EXPECT_EQ(report.query_frames, 6);
  EXPECT_EQ(report.mapping_frames, 0);
  EXPECT_EQ(report.masks, 2);
  const Kapture query_gt = ReadKapture(out / "query_gt");
  EXPECT_EQ(query_gt.records_camera.size(), 6u);
  EXPECT_EQ(query_gt.trajectories.size(), 6u);
  const cv::Mat read = ReadMaskIfPresent(out / "query_gt", "rgb/100.100000.png");
  ASSERT_FALSE(read.empty());
  EXPECT_EQ(cv::countNonZero(read != mask), 0);
  EXPECT_TRUE(ReadMaskIfPresent(out / "query_gt", "rgb/100.200000.png").empty());
  // A mask of the wrong size names its file, and nothing is written.
  cv::imwrite((in / "masks" / "rgb" / "100.300000.png").string(), cv::Mat::zeros(6, 8, CV_16UC1));
  const auto out2 = test::MakeTempDir("tum_bad_mask") / "ds";
  try {
    ImportTum(in, out2, options);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("100.300000.png"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(out2));
}

// A TUM folder of two frames (RGB at 100.1 and 100.3 s; depth 50 ms after each)
// whose camera turns about its optical axis at 90 deg/s and moves along x at
// 1 m/s (groundtruth every 50 ms from 99.99 s); 32x24 pinhole images, f = 40 px;
// depth 1 m left of column 16, 2 m from it on.
fs::path MakeMovingTum(bool rotate) {
  const auto dir = test::MakeTempDir("tum_moving");
  fs::create_directories(dir / "rgb");
  fs::create_directories(dir / "depth");
  std::ofstream assoc(dir / "associations.txt"), gt(dir / "groundtruth.txt");
  for (const auto& [t, td] : {std::pair<std::string, std::string>{"100.100000", "100.150000"},
                              {"100.300000", "100.350000"}}) {
    cv::imwrite((dir / "rgb" / (t + ".png")).string(), cv::Mat(24, 32, CV_8UC3, cv::Scalar(9, 9, 9)));
    cv::Mat depth(24, 32, CV_16UC1, cv::Scalar(5000));
    depth.colRange(16, 32).setTo(10000);
    cv::imwrite((dir / "depth" / (td + ".png")).string(), depth);
    assoc << t << " rgb/" << t << ".png " << td << " depth/" << td << ".png\n";
  }
  gt << "# timestamp tx ty tz qx qy qz qw\n";
  gt.precision(12);
  for (int k = 0; k <= 12; ++k) {
    const double t = 99.99 + 0.05 * k;
    const double half_angle = rotate ? 0.5 * (90.0 * M_PI / 180.0) * (t - 99.99) : 0.0;
    gt << t << " " << (t - 99.99) << " 0 0 0 0 " << std::sin(half_angle) << " " << std::cos(half_angle) << "\n";
  }
  std::ofstream(dir / "camera.txt") << "PINHOLE 32 24 40 40 15.5 11.5\n";
  return dir;
}

// The pose of a frame stamped t is the groundtruth SLERPed at t - image_delay_s:
// at 90 deg/s and 1 m/s, the frame stamped 100.1 s with a 20 ms delay turned
// 90 * (100.08 - 99.99) = 8.1 deg (9.9 deg at its stamp) and sits at x = 0.09 m.
TEST(TumImport, ImageDelayTakesThePoseBeforeTheTimestamp) {
  const auto in = MakeMovingTum(true);
  for (const double delay : {0.0, 0.02}) {
    const auto out = test::MakeTempDir("tum_delay") / "ds";
    TumImportOptions options;
    options.image_delay_s = delay;
    ImportTum(in, out, options);
    const Kapture mapping = ReadKapture(out / "mapping");
    ASSERT_EQ(mapping.records_camera.size(), 2u);
    const auto cam_from_world = mapping.CamFromWorld(mapping.records_camera[0]);
    ASSERT_TRUE(cam_from_world.has_value());
    const double expected_deg = 90.0 * (100.1 - delay - 99.99);
    EXPECT_NEAR(RotationErrorDeg(*cam_from_world, Rigid3d()), expected_deg, 1e-6) << "delay " << delay;
    const Eigen::Vector3d about = cam_from_world->rotation.vec().normalized();
    EXPECT_NEAR(std::abs(about.z()), 1.0, 1e-9);
    EXPECT_NEAR(CameraCenterInWorld(*cam_from_world).x(), 100.1 - delay - 99.99, 1e-9);
  }
  TumImportOptions bad;
  bad.image_delay_s = std::nan("");
  std::string why;
  EXPECT_FALSE(bad.Check(&why));
  EXPECT_NE(why.find("--image-delay"), std::string::npos) << why;
}

// The depth frame 50 ms after its RGB frame was taken 5 cm further along x: with
// align_depth its readings move to where the RGB camera sees them (f * 0.05 / z:
// 2 px at 1 m, 1 px at 2 m), the near side covering the far one at column 17;
// without, the depth edge stays at column 16.
TEST(TumImport, AlignDepthWarpsTheDepthFrameToTheRgbInstant) {
  const auto in = MakeMovingTum(false);
  for (const bool align : {false, true}) {
    const auto out = test::MakeTempDir("tum_align") / "ds";
    TumImportOptions options;
    options.align_depth = align;
    const TumImportReport report = ImportTum(in, out, options);
    EXPECT_EQ(report.depth_aligned, align ? 2 : 0);
    const Kapture mapping = ReadKapture(out / "mapping");
    const KaptureRecord* d = mapping.DepthRecordFor(mapping.records_camera[0]);
    ASSERT_NE(d, nullptr);
    const cv::Mat depth = ReadKaptureDepth(RecordPath(out / "mapping", *d).string(), 32, 24);
    const int row = 12;
    if (!align) {
      EXPECT_FLOAT_EQ(depth.at<float>(row, 15), 1.f);
      EXPECT_FLOAT_EQ(depth.at<float>(row, 16), 2.f);
      continue;
    }
    EXPECT_EQ(depth.at<float>(row, 0), 0.f);  // nothing was seen there at the depth instant
    EXPECT_EQ(depth.at<float>(row, 1), 0.f);
    EXPECT_FLOAT_EQ(depth.at<float>(row, 2), 1.f);
    EXPECT_FLOAT_EQ(depth.at<float>(row, 17), 1.f);
    EXPECT_FLOAT_EQ(depth.at<float>(row, 18), 2.f);
    EXPECT_FLOAT_EQ(depth.at<float>(row, 31), 2.f);
  }
}

class TumRealData : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const fs::path data = test::SharedDataDir();
    if (data.empty()) return;
    out_ = new fs::path(test::MakeTempDir("tum_real") / "ds");
    TumImportOptions options;
    options.query_every = 5;
    report_ = new TumImportReport(ImportTum(data / "tum_fr1_rpy_dev", *out_, options));
  }
  static void TearDownTestSuite() {
    if (out_) fs::remove_all(out_->parent_path());
    delete out_;
    delete report_;
    out_ = nullptr;
    report_ = nullptr;
  }
  static fs::path* out_;
  static TumImportReport* report_;
};
fs::path* TumRealData::out_ = nullptr;
TumImportReport* TumRealData::report_ = nullptr;

TEST_F(TumRealData, Gives119FramesWithGroundTruthOnlyInQueryGt) {
  DND_REQUIRE_SHARED_DATA(test::SharedDataDir());
  ASSERT_NE(report_, nullptr);
  const Kapture mapping = ReadKapture(*out_ / "mapping");
  const Kapture query = ReadKapture(*out_ / "query");
  const Kapture query_gt = ReadKapture(*out_ / "query_gt");
  EXPECT_EQ(mapping.records_camera.size() + query.records_camera.size(), 119u);
  EXPECT_EQ(query.records_camera.size(), 24u);  // frames 2, 7, ..., 117
  EXPECT_FALSE(query.HasTrajectories());
  EXPECT_FALSE(query.HasDepth());
  EXPECT_FALSE(fs::exists(*out_ / "query" / "sensors" / "trajectories.txt"));
  EXPECT_FALSE(fs::exists(*out_ / "query" / "sensors" / "records_depth.txt"));
  EXPECT_EQ(query_gt.trajectories.size(), 24u);
  EXPECT_EQ(query_gt.records_depth.size(), 24u);
  for (const auto& r : query.records_camera) {
    EXPECT_TRUE(fs::is_regular_file(RecordPath(*out_ / "query", r))) << r.path;
    EXPECT_TRUE(query_gt.trajectories.count({r.timestamp, r.sensor_id}));
    // No query frame leaks into the mapping side.
    EXPECT_FALSE(mapping.trajectories.count({r.timestamp, r.sensor_id}));
  }
  EXPECT_EQ(mapping.trajectories.size(), 95u);
  EXPECT_EQ(mapping.records_depth.size(), 95u);
  const Camera& cam = mapping.Sensor("cam0").camera;
  EXPECT_EQ(cam.model, CameraModel::kFullOpenCV);
  EXPECT_EQ(cam.width, 640);
}

// Reprojects one mapping frame's depth into its neighbour with the GT poses and
// the distorted camera model; the depth predicted there must agree with the
// neighbour's own depth. This checks poses (direction, interpolation), pixel
// convention and distortion together.
TEST_F(TumRealData, DepthReprojectsConsistentlyIntoNeighbour) {
  DND_REQUIRE_SHARED_DATA(test::SharedDataDir());
  ASSERT_NE(report_, nullptr);
  const fs::path root = *out_ / "mapping";
  const Kapture mapping = ReadKapture(root);
  const Camera& cam = mapping.Sensor("cam0").camera;
  const KaptureRecord& a = mapping.records_camera[10];
  const KaptureRecord& b = mapping.records_camera[11];  // 0.1 s later
  const Rigid3d a_from_world = *mapping.CamFromWorld(a);
  const Rigid3d b_from_world = *mapping.CamFromWorld(b);
  const Rigid3d b_from_a = b_from_world * a_from_world.Inverse();
  const cv::Mat depth_a = ReadKaptureDepth(RecordPath(root, *mapping.DepthRecordFor(a)).string(), 640, 480);
  const cv::Mat depth_b = ReadKaptureDepth(RecordPath(root, *mapping.DepthRecordFor(b)).string(), 640, 480);

  auto median_rel = [&](const Rigid3d& transform, const Camera& cam) {
    std::vector<double> rel;
    for (int y = 0; y < 480; y += 2) {
      for (int x = 0; x < 640; x += 2) {
        const float d = depth_a.at<float>(y, x);
        if (!(d > 0.3f && d < 4.f)) continue;
        const Eigen::Vector3d point_in_a = cam.CamFromImg(Eigen::Vector2d(x, y)) * d;
        const Eigen::Vector3d point_in_b = transform * point_in_a;
        if (point_in_b.z() <= 0.1) continue;
        const Eigen::Vector2d pixel = cam.ImgFromCam(point_in_b);
        const int u = static_cast<int>(std::lround(pixel.x()));
        const int v = static_cast<int>(std::lround(pixel.y()));
        if (u < 0 || v < 0 || u >= 640 || v >= 480) continue;
        const float db = depth_b.at<float>(v, u);
        if (!(db > 0.f)) continue;
        rel.push_back(std::abs(db - point_in_b.z()) / db);
      }
    }
    if (rel.size() < 1000) return 1.0;
    std::nth_element(rel.begin(), rel.begin() + rel.size() / 2, rel.end());
    return rel[rel.size() / 2];
  };
  const double consistent = median_rel(b_from_a, cam);
  // The wrong direction must be clearly worse, or the test proves nothing.
  const double wrong_direction = median_rel(b_from_a.Inverse(), cam);
  const double identity = median_rel(Rigid3d(), cam);
  // Printed for information: between neighbours 0.1 s apart the distortion changes
  // depth consistency little (both frames map rays almost alike), so it is not asserted.
  Camera pinhole = Camera::Pinhole(640, 480, cam.FocalX(), cam.FocalY(), cam.PrincipalX(), cam.PrincipalY());
  const double no_distortion = median_rel(b_from_a, pinhole);
  std::cout << "median relative depth difference: GT poses " << consistent << ", inverted "
            << wrong_direction << ", identity " << identity << ", GT poses without distortion "
            << no_distortion << "\n";
  EXPECT_LT(consistent, 0.03);
  EXPECT_GT(wrong_direction, 2 * consistent);
  EXPECT_GT(identity, 2 * consistent);
}

}  // namespace
}  // namespace dnd
