#include "datasets/kapture.h"

#include <gtest/gtest.h>

#include <fstream>

#include "core/depth_io.h"
#include "core/error.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

Rigid3d Pose(double angle, const Eigen::Vector3d& axis, const Eigen::Vector3d& t) {
  return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(angle, axis.normalized())), t);
}

void ExpectPoseNear(const Rigid3d& a, const Rigid3d& b, double tol = 1e-12) {
  EXPECT_LT(a.rotation.angularDistance(b.rotation), tol);
  EXPECT_LT((a.translation - b.translation).norm(), tol);
}

Kapture MakeKapture() {
  Kapture k;
  Camera cam = Camera::FromModel("FULL_OPENCV", 640, 480,
                                 {517.3, 516.5, 318.6, 255.3, 0.2624, -0.9531, -0.0054, 0.0026,
                                  1.1633, 0, 0, 0});
  k.sensors["cam0"] = {"cam0", "front", "camera", cam};
  k.sensors["cam1"] = {"cam1", "", "camera", Camera::Pinhole(320, 240, 300.1, 301.2, 159.5, 119.5)};
  k.sensors["cam0_depth"] = {"cam0_depth", "depth", "depth", cam};
  k.rigs.push_back({"rig", "cam1", Pose(0.1, {0, 1, 0}, {0.2, 0, 0})});
  k.rigs.push_back({"rig", "cam0", Rigid3d()});
  k.trajectories[{100, "cam0"}] = Pose(0.3, {1, 2, 3}, {1.0 / 3.0, -2, 0.5});
  k.trajectories[{200, "rig"}] = Pose(-1.2, {0, 0, 1}, {4, 5, 6});
  k.records_camera = {{100, "cam0", "rgb/100.jpg"}, {200, "cam1", "cam1/200.png"}};
  k.records_depth = {{100, "cam0_depth", DepthPathForImage("rgb/100.jpg")}};
  return k;
}

TEST(Kapture, WriteReadRoundTripKeepsEverything) {
  const auto dir = test::MakeTempDir("kapture_rt");
  const Kapture k = MakeKapture();
  WriteKapture(dir, k);
  // Header line as kapture 1.1 writes it.
  std::ifstream in(dir / "sensors" / "sensors.txt");
  std::string first;
  std::getline(in, first);
  EXPECT_EQ(first, "# kapture format: 1.1");

  const Kapture r = ReadKapture(dir);
  ASSERT_EQ(r.sensors.size(), 3u);
  for (const auto& [id, s] : k.sensors) {
    const auto& t = r.sensors.at(id);
    EXPECT_EQ(t.name, s.name);
    EXPECT_EQ(t.type, s.type);
    EXPECT_EQ(t.camera.model, s.camera.model);
    EXPECT_EQ(t.camera.width, s.camera.width);
    EXPECT_EQ(t.camera.height, s.camera.height);
    EXPECT_EQ(t.camera.params, s.camera.params);  // shortest round-trip formatting: exact
  }
  ASSERT_EQ(r.rigs.size(), 2u);
  EXPECT_EQ(r.rigs[0].rig_id, "rig");
  EXPECT_EQ(r.rigs[0].sensor_id, "cam1");
  ExpectPoseNear(r.rigs[0].sensor_from_rig, k.rigs[0].sensor_from_rig);
  ASSERT_EQ(r.trajectories.size(), 2u);
  for (const auto& [key, pose] : k.trajectories) ExpectPoseNear(r.trajectories.at(key), pose);
  ASSERT_EQ(r.records_camera.size(), 2u);
  EXPECT_EQ(r.records_camera[1].path, "cam1/200.png");
  ASSERT_EQ(r.records_depth.size(), 1u);
  EXPECT_EQ(r.records_depth[0].path, "rgb/100.depth");

  // Poses through the rig: cam1_from_world = cam1_from_rig * rig_from_world.
  const auto cam1 = r.CamFromWorld(r.records_camera[1]);
  ASSERT_TRUE(cam1.has_value());
  ExpectPoseNear(*cam1, k.rigs[0].sensor_from_rig * k.trajectories.at({200, "rig"}), 1e-12);
  const KaptureRecord* d = r.DepthRecordFor(r.records_camera[0]);
  ASSERT_NE(d, nullptr);
  EXPECT_EQ(d->sensor_id, "cam0_depth");
  EXPECT_EQ(r.DepthRecordFor(r.records_camera[1]), nullptr);  // ts 200 has no depth
  EXPECT_EQ(r.DepthRecordForImagePath(r.records_camera[0].path), d);
  EXPECT_EQ(r.DepthRecordForImagePath(r.records_camera[1].path), nullptr);
  EXPECT_EQ(r.DepthRecordForImagePath("no/such.png"), nullptr);
}

TEST(Kapture, TrajectoriesFileRoundTripBothDigitsAndMalformedLine) {
  const auto dir = test::MakeTempDir("kapture_trajectories");
  KaptureTrajectories poses;
  poses[{300, "cam1"}] = Pose(2.9, {-0.3, 1, 0.1}, {1e-7, -123.456789012345, 0.1 + 0.2});
  poses[{100, "cam0"}] = Pose(0.3, {1, 2, 3}, {0.5, -1.0 / 3.0, 2e5});
  poses[{100, "rig"}] = Pose(M_PI, {0, 0, 1}, {0, 0, 0});
  for (const PoseDigits digits : {PoseDigits::kShortest, PoseDigits::kSignificant17}) {
    const fs::path path = dir / "est.txt";
    WriteKaptureTrajectories(path, poses, digits);
    const KaptureTrajectories back = ReadKaptureTrajectories(path);
    ASSERT_EQ(back.size(), poses.size());
    for (const auto& [key, pose] : poses) {
      // Both formats read back to the very same doubles.
      const Rigid3d& read = back.at(key);
      EXPECT_EQ(read.rotation.coeffs(), pose.rotation.coeffs()) << key.first << " " << key.second;
      EXPECT_EQ(read.translation, pose.translation) << key.first << " " << key.second;
    }
    const std::string text = ReadTextFile(path);
    EXPECT_EQ(text.rfind("# kapture format: 1.1\n# timestamp, device_id, qw, qx, qy, qz, tx, ty, tz\n100, cam0, ", 0),
              0u);
  }
  // No poses: the header alone, which reads back as no poses.
  WriteKaptureTrajectories(dir / "none.txt", {});
  EXPECT_TRUE(ReadKaptureTrajectories(dir / "none.txt").empty());
  // A line with 8 fields: the error names the file and the line.
  std::ofstream(dir / "bad.txt") << "# kapture format: 1.1\n100, cam0, 1, 0, 0, 0, 1, 2, 3\n101, cam0, 1, 0, 0, 0, 1, 2\n";
  try {
    ReadKaptureTrajectories(dir / "bad.txt");
    FAIL() << "a malformed line was accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.line(), 3);
    EXPECT_NE(std::string(e.what()).find("bad.txt:3"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ReadKaptureTrajectories(dir / "absent.txt"), InputError);
}

TEST(Kapture, DepthRecordFilesRoundTrip) {
  const auto dir = test::MakeTempDir("kapture_depth");
  Kapture k = MakeKapture();
  WriteKapture(dir, k);
  cv::Mat depth(480, 640, CV_32FC1);
  cv::randu(depth, 0.1, 9.0);
  depth.at<float>(3, 4) = 0.f;
  WriteKaptureDepth(RecordPath(dir, k.records_depth[0]).string(), depth);
  const Kapture r = ReadKapture(dir);
  const KaptureSensor& sensor = r.Sensor(r.records_depth[0].sensor_id);
  const cv::Mat back = ReadKaptureDepth(RecordPath(dir, r.records_depth[0]).string(),
                                        sensor.camera.width, sensor.camera.height);
  EXPECT_EQ(cv::norm(back, depth, cv::NORM_INF), 0.0);
  // A file of the wrong size names the file.
  try {
    ReadKaptureDepth(RecordPath(dir, r.records_depth[0]).string(), 320, 240);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("100.depth"), std::string::npos) << e.what();
  }
}

TEST(Kapture, PathsFollowTheLayout) {
  EXPECT_EQ(DepthPathForImage("rgb/1305031229.528748.jpg"), "rgb/1305031229.528748.depth");
  EXPECT_EQ(MaskPath("/d/query_gt", "rgb/a.jpg"), fs::path("/d/query_gt/masks/rgb/a.jpg.png"));
  EXPECT_EQ(RecordPath("/d", {0, "cam0", "rgb/a.jpg"}), fs::path("/d/sensors/records_data/rgb/a.jpg"));
}

TEST(Kapture, MaskIfPresentReadsTheMaskOrNothing) {
  const auto dir = test::MakeTempDir("kapture_mask");
  cv::Mat mask(4, 6, CV_16U, cv::Scalar(0));
  mask.at<uint16_t>(1, 2) = 7;
  WriteMask16(MaskPath(dir, "q00/000001.png").string(), mask);
  const cv::Mat read = ReadMaskIfPresent(dir, "q00/000001.png");
  ASSERT_EQ(read.type(), CV_16U);
  EXPECT_EQ(cv::norm(read, mask, cv::NORM_INF), 0.0);
  EXPECT_TRUE(ReadMaskIfPresent(dir, "q00/000002.png").empty());  // no file: nobody in the frame
  std::ofstream(MaskPath(dir, "q00/000003.png")) << "not a png";
  EXPECT_THROW(ReadMaskIfPresent(dir, "q00/000003.png"), InputError);
}

// Writes a kapture, breaks one line of one file, and expects InputError with that
// file and line.
void ExpectMalformed(const std::string& file, int line_number, const std::string& bad_line,
                     const std::string& expected_in_message = "") {
  const auto dir = test::MakeTempDir("kapture_bad");
  WriteKapture(dir, MakeKapture());
  const fs::path path = dir / "sensors" / file;
  std::ifstream in(path);
  std::vector<std::string> lines;
  for (std::string l; std::getline(in, l);) lines.push_back(l);
  in.close();
  ASSERT_LT(line_number - 1, static_cast<int>(lines.size()) + 1);
  if (line_number - 1 < static_cast<int>(lines.size())) lines[line_number - 1] = bad_line;
  else lines.push_back(bad_line);
  std::ofstream out(path);
  for (const auto& l : lines) out << l << "\n";
  out.close();
  try {
    ReadKapture(dir);
    FAIL() << "expected InputError for " << file << ":" << line_number;
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), path.string());
    EXPECT_EQ(e.line(), line_number) << e.what();
    const std::string what = e.what();
    EXPECT_NE(what.find(path.string() + ":" + std::to_string(line_number)), std::string::npos) << what;
    if (!expected_in_message.empty()) EXPECT_NE(what.find(expected_in_message), std::string::npos) << what;
  }
}

TEST(Kapture, MalformedLinesNameFileAndLine) {
  // Line 1 is the header, line 2 the column comment, data from line 3.
  ExpectMalformed("trajectories.txt", 3, "100, cam0, 1, 0, 0, 0, 1, 2");  // 8 fields
  ExpectMalformed("trajectories.txt", 4, "abc, cam0, 1, 0, 0, 0, 1, 2, 3", "timestamp");
  ExpectMalformed("trajectories.txt", 3, "100, cam0, 1, 0, 0, zero, 1, 2, 3", "qz");
  ExpectMalformed("trajectories.txt", 3, "100, nobody, 1, 0, 0, 0, 1, 2, 3", "unknown device");
  ExpectMalformed("records_camera.txt", 4, "300, cam9, x.jpg", "unknown sensor");
  ExpectMalformed("records_camera.txt", 3, "300, cam0_depth, x.jpg", "type");
  ExpectMalformed("records_camera.txt", 3, "300, cam0, ../../etc/passwd", "inside");
  ExpectMalformed("records_depth.txt", 3, "300, cam0_depth", "3");
  ExpectMalformed("sensors.txt", 3, "cam0, front, camera, FISHEYE_X, 640, 480, 1, 2, 3", "FISHEYE_X");
  ExpectMalformed("sensors.txt", 3, "cam0, front, camera, PINHOLE, 640, 480, 1, 2, 3", "cam0");
  ExpectMalformed("sensors.txt", 3, "cam0, front, camera, PINHOLE, -640, 480, 1, 2, 3, 4", "size");
  ExpectMalformed("sensors.txt", 3, "cam0, front, lidar, PINHOLE, 640, 480, 1, 2, 3, 4", "lidar");
  ExpectMalformed("rigs.txt", 3, "rig, cam1, 1, 0, 0, 0, 0, 0", "9");
}

TEST(Kapture, MissingFolderOrSensorsThrows) {
  const auto dir = test::MakeTempDir("kapture_missing");
  EXPECT_THROW(ReadKapture(dir / "nope"), InputError);
  try {
    ReadKapture(dir);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("sensors.txt"), std::string::npos);
  }
}

TEST(Kapture, OptionalFilesMayBeAbsentAndStaleOnesAreRemoved) {
  const auto dir = test::MakeTempDir("kapture_opt");
  WriteKapture(dir, MakeKapture());
  Kapture query;
  query.sensors["cam0"] = MakeKapture().sensors.at("cam0");
  query.records_camera = {{100, "cam0", "rgb/100.jpg"}};
  WriteKapture(dir, query);  // overwrite: no poses, no depth
  EXPECT_FALSE(fs::exists(dir / "sensors" / "trajectories.txt"));
  EXPECT_FALSE(fs::exists(dir / "sensors" / "records_depth.txt"));
  const Kapture r = ReadKapture(dir);
  EXPECT_FALSE(r.HasTrajectories());
  EXPECT_FALSE(r.HasDepth());
  EXPECT_FALSE(r.CamFromWorld(r.records_camera[0]).has_value());
}

TEST(Kapture, ReadsHandWrittenFileWithVariableSpacing) {
  const auto dir = test::MakeTempDir("kapture_hand");
  fs::create_directories(dir / "sensors");
  std::ofstream(dir / "sensors" / "sensors.txt")
      << "# kapture format: 1.1\n# sensor_id, name, sensor_type, [sensor_params]+\n\n"
         "cam0,cam,camera,SIMPLE_PINHOLE,  64 ,48,50,31.5,23.5\r\n";
  std::ofstream(dir / "sensors" / "trajectories.txt")
      << "# kapture format: 1.1\n7,cam0,0.5,0.5,0.5,0.5,1,2,3\n";
  const Kapture r = ReadKapture(dir);
  EXPECT_EQ(r.sensors.at("cam0").camera.model, CameraModel::kSimplePinhole);
  EXPECT_EQ(r.sensors.at("cam0").camera.width, 64);
  EXPECT_NEAR(r.trajectories.at({7, "cam0"}).rotation.w(), 0.5, 1e-12);
}

}  // namespace
}  // namespace dnd
