#include "datasets/colmap_model.h"

#include <gtest/gtest.h>

#include <fstream>
#include <random>

#include "core/error.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

ColmapModel MakeModel() {
  ColmapModel m;
  m.cameras[1] = {1, Camera::FromModel("FULL_OPENCV", 640, 480,
                                       {517.3, 516.5, 318.6, 255.3, 0.2624, -0.9531, -0.0054,
                                        0.0026, 1.1633, 0, 0, 0})};
  m.cameras[3] = {3, Camera::FromModel("SIMPLE_RADIAL", 320, 240, {300, 159.5, 119.5, 0.01})};
  m.cameras[4] = {4, Camera::FromModel("PINHOLE", 100, 80, {90, 91, 49.5, 39.5})};
  m.cameras[5] = {5, Camera::FromModel("SIMPLE_PINHOLE", 100, 80, {90, 49.5, 39.5})};
  m.cameras[6] = {6, Camera::FromModel("RADIAL", 100, 80, {90, 49.5, 39.5, 0.1, -0.02})};
  m.cameras[7] = {7, Camera::FromModel("OPENCV", 100, 80, {90, 91, 49.5, 39.5, 0.1, -0.02, 0.001, 0.002})};
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  for (uint32_t id : {2u, 5u, 9u}) {
    ColmapImage im;
    im.image_id = id;
    im.camera_id = id == 5 ? 3 : 1;
    im.name = "rgb/" + std::to_string(id) + ".jpg";
    im.cam_from_world = Rigid3d(Eigen::Quaterniond(u(rng), u(rng), u(rng), u(rng)).normalized(),
                                Eigen::Vector3d(u(rng), u(rng), u(rng)));
    for (int k = 0; k < 4; ++k) {
      im.points2D.push_back({100 * (u(rng) + 1), 100 * (u(rng) + 1)});
      im.point3D_ids.push_back(k % 2 ? kColmapInvalidPoint3DId : 10 + k);
    }
    m.images[id] = im;
  }
  m.images[11] = {11, 4, "empty.png", Rigid3d(), {}, {}};  // no 2D points
  for (uint64_t pid : {10u, 12u}) {
    ColmapPoint3D p;
    p.point3D_id = pid;
    p.point_in_world = {u(rng), u(rng), 3 + u(rng)};
    p.color = {12, 200, 255};
    p.error = 0.75;
    p.track = {{2, static_cast<uint32_t>(pid - 10)}, {5, static_cast<uint32_t>(pid - 10)}};
    m.points3D[pid] = p;
  }
  return m;
}

void ExpectModelsEqual(const ColmapModel& a, const ColmapModel& b, double tol) {
  ASSERT_EQ(a.cameras.size(), b.cameras.size());
  for (const auto& [id, c] : a.cameras) {
    const auto& d = b.cameras.at(id);
    EXPECT_EQ(c.camera.model, d.camera.model);
    EXPECT_EQ(c.camera.width, d.camera.width);
    EXPECT_EQ(c.camera.height, d.camera.height);
    ASSERT_EQ(c.camera.params.size(), d.camera.params.size());
    for (size_t i = 0; i < c.camera.params.size(); ++i) {
      EXPECT_NEAR(c.camera.params[i], d.camera.params[i], tol);
    }
  }
  ASSERT_EQ(a.images.size(), b.images.size());
  for (const auto& [id, im] : a.images) {
    const auto& jm = b.images.at(id);
    EXPECT_EQ(im.camera_id, jm.camera_id);
    EXPECT_EQ(im.name, jm.name);
    EXPECT_LT(im.cam_from_world.rotation.angularDistance(jm.cam_from_world.rotation), 1e-12);
    EXPECT_LT((im.cam_from_world.translation - jm.cam_from_world.translation).norm(), 1e-12);
    ASSERT_EQ(im.points2D.size(), jm.points2D.size());
    for (size_t k = 0; k < im.points2D.size(); ++k) {
      EXPECT_NEAR((im.points2D[k] - jm.points2D[k]).norm(), 0.0, tol);
      EXPECT_EQ(im.point3D_ids[k], jm.point3D_ids[k]);
    }
  }
  ASSERT_EQ(a.points3D.size(), b.points3D.size());
  for (const auto& [id, p] : a.points3D) {
    const auto& q = b.points3D.at(id);
    EXPECT_NEAR((p.point_in_world - q.point_in_world).norm(), 0.0, tol);
    EXPECT_EQ(p.color, q.color);
    EXPECT_DOUBLE_EQ(p.error, q.error);
    ASSERT_EQ(p.track.size(), q.track.size());
    for (size_t k = 0; k < p.track.size(); ++k) {
      EXPECT_EQ(p.track[k].image_id, q.track[k].image_id);
      EXPECT_EQ(p.track[k].point2D_idx, q.track[k].point2D_idx);
    }
  }
}

TEST(ColmapModel, BinaryRoundTripIsExact) {
  const auto dir = test::MakeTempDir("colmap_bin");
  const ColmapModel m = MakeModel();
  WriteColmapModel(dir, m, ColmapFormat::kBinary);
  EXPECT_TRUE(fs::exists(dir / "cameras.bin"));
  EXPECT_TRUE(fs::exists(dir / "images.bin"));
  EXPECT_TRUE(fs::exists(dir / "points3D.bin"));
  // +0.5 then -0.5 may cost one ulp; 1e-12 px is far below anything that matters.
  ExpectModelsEqual(m, ReadColmapModel(dir), 1e-12);
}

TEST(ColmapModel, TextRoundTripIsExact) {
  const auto dir = test::MakeTempDir("colmap_txt");
  const ColmapModel m = MakeModel();
  WriteColmapModel(dir, m, ColmapFormat::kText);
  ExpectModelsEqual(m, ReadColmapModel(dir), 1e-12);
}

TEST(ColmapModel, BinaryFileSizesMatchCOLMAPLayout) {
  const auto dir = test::MakeTempDir("colmap_layout");
  ColmapModel m;
  m.cameras[1] = {1, Camera::Pinhole(640, 480, 500, 500, 319.5, 239.5)};
  ColmapImage im{7, 1, "a.jpg", Rigid3d(), {{1, 2}, {3, 4}}, {kColmapInvalidPoint3DId, 0}};
  m.images[7] = im;
  ColmapPoint3D p;
  p.point3D_id = 0;
  p.track = {{7, 1}};
  m.points3D[0] = p;
  WriteColmapModel(dir, m, ColmapFormat::kBinary);
  EXPECT_EQ(fs::file_size(dir / "cameras.bin"), 8u + 4 + 4 + 8 + 8 + 4 * 8);
  EXPECT_EQ(fs::file_size(dir / "images.bin"), 8u + 4 + 7 * 8 + 4 + 6 + 8 + 2 * 24);
  EXPECT_EQ(fs::file_size(dir / "points3D.bin"), 8u + 8 + 24 + 3 + 8 + 8 + 8);
}

TEST(ColmapModel, HalfPixelConventionAtTheBoundary) {
  const auto dir = test::MakeTempDir("colmap_half");
  ColmapModel m;
  m.cameras[1] = {1, Camera::Pinhole(640, 480, 500, 501, 319.5, 239.5)};
  m.images[1] = {1, 1, "a.jpg", Rigid3d(), {{0, 0}, {10.25, 20.75}}, {kColmapInvalidPoint3DId, kColmapInvalidPoint3DId}};
  WriteColmapModel(dir, m, ColmapFormat::kText);
  // The file holds COLMAP's convention: the principal point of a centred 640x480
  // camera is (320, 240) and the top-left pixel centre is (0.5, 0.5).
  std::ifstream cams(dir / "cameras.txt");
  std::string line, cam_line;
  while (std::getline(cams, line)) if (!line.empty() && line[0] != '#') cam_line = line;
  EXPECT_EQ(cam_line, "1 PINHOLE 640 480 500 501 320 240");
  std::ifstream ims(dir / "images.txt");
  std::vector<std::string> data;
  while (std::getline(ims, line)) if (line.empty() || line[0] != '#') data.push_back(line);
  ASSERT_GE(data.size(), 2u);
  EXPECT_EQ(data[1], "0.5 0.5 -1 10.75 21.25 -1");
  // Helpers agree.
  EXPECT_EQ(ColmapPixelFromDnd({0, 0}), Eigen::Vector2d(0.5, 0.5));
  EXPECT_EQ(DndPixelFromColmap({0.5, 0.5}), Eigen::Vector2d(0, 0));
  const auto params = ColmapParamsFromCamera(Camera::FromModel("SIMPLE_RADIAL", 10, 10, {5, 4.5, 4.5, 0.1}));
  EXPECT_EQ(params, (std::vector<double>{5, 5, 5, 0.1}));
  // A point projected by dnd lands 0.5 px off in COLMAP's file, the same ray.
  const Camera back = ReadColmapModel(dir).cameras.at(1).camera;
  EXPECT_DOUBLE_EQ(back.PrincipalX(), 319.5);
  EXPECT_DOUBLE_EQ(back.PrincipalY(), 239.5);
}

TEST(ColmapModel, ModelIdsAreCOLMAPs) {
  EXPECT_EQ(ColmapModelId(CameraModel::kSimplePinhole), 0);
  EXPECT_EQ(ColmapModelId(CameraModel::kPinhole), 1);
  EXPECT_EQ(ColmapModelId(CameraModel::kSimpleRadial), 2);
  EXPECT_EQ(ColmapModelId(CameraModel::kRadial), 3);
  EXPECT_EQ(ColmapModelId(CameraModel::kOpenCV), 4);
  EXPECT_EQ(ColmapModelId(CameraModel::kFullOpenCV), 6);
  for (int id : {0, 1, 2, 3, 4, 6}) EXPECT_EQ(ColmapModelId(CameraModelFromColmapId(id)), id);
  EXPECT_THROW(CameraModelFromColmapId(5), InputError);  // OPENCV_FISHEYE: unsupported
}

TEST(ColmapModel, MalformedOrUnknownInputNamesTheFile) {
  const auto dir = test::MakeTempDir("colmap_bad");
  WriteColmapModel(dir, MakeModel(), ColmapFormat::kText);
  {
    std::ofstream(dir / "cameras.txt") << "# c\n1 PINHOLE 640 480 1 2 3 4\n2 FOV 640 480 1 2 3 4 5\n";
    try {
      ReadColmapModel(dir);
      FAIL();
    } catch (const InputError& e) {
      EXPECT_EQ(e.line(), 3);
      EXPECT_NE(std::string(e.what()).find("cameras.txt:3"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("FOV"), std::string::npos) << e.what();
    }
  }
  {
    std::ofstream(dir / "cameras.txt") << "1 PINHOLE 640 480 1 2 3\n";
    EXPECT_THROW(ReadColmapModel(dir), InputError);
  }
  WriteColmapModel(dir, MakeModel(), ColmapFormat::kBinary);
  {
    // Truncated binary.
    const auto size = fs::file_size(dir / "images.bin");
    fs::resize_file(dir / "images.bin", size - 5);
    try {
      ReadColmapModel(dir);
      FAIL();
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("images.bin"), std::string::npos) << e.what();
    }
  }
  EXPECT_THROW(ReadColmapModel(dir / "absent"), InputError);
}

TEST(ColmapModel, ImageWithUnknownCameraIsRejected) {
  const auto dir = test::MakeTempDir("colmap_cam");
  ColmapModel m = MakeModel();
  m.images[2].camera_id = 99;
  EXPECT_THROW(WriteColmapModel(dir, m, ColmapFormat::kBinary), InputError);
}

TEST(ColmapModel, KaptureConversionKeepsPosesAndCameras) {
  Kapture k;
  const Camera cam = Camera::FromModel("OPENCV", 64, 48, {50, 51, 31.5, 23.5, 0.1, 0.01, 0, 0});
  k.sensors["cam0"] = {"cam0", "", "camera", cam};
  k.sensors["cam0_depth"] = {"cam0_depth", "", "depth", cam};
  const Rigid3d pose(Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 1, 0).normalized())),
                     Eigen::Vector3d(1, 2, 3));
  k.trajectories[{5, "cam0"}] = pose;
  k.records_camera = {{5, "cam0", "rgb/5.jpg"}, {6, "cam0", "rgb/6.jpg"}};  // 6 has no pose
  KaptureColmapIds ids;
  const ColmapModel m = ColmapModelFromKapture(k, true, &ids);
  ASSERT_EQ(m.cameras.size(), 1u);  // depth sensors are not COLMAP cameras
  ASSERT_EQ(m.images.size(), 1u);
  EXPECT_EQ(ids.camera_id_of_sensor.at("cam0"), 1u);
  EXPECT_EQ(ids.image_id_of_name.at("rgb/5.jpg"), 1u);
  EXPECT_EQ(m.images.at(1).name, "rgb/5.jpg");
  EXPECT_LT(m.images.at(1).cam_from_world.rotation.angularDistance(pose.rotation), 1e-15);
  EXPECT_THROW(ColmapModelFromKapture(k, false), InputError);

  // kapture -> COLMAP files -> kapture: same pose, same intrinsics.
  const auto dir = test::MakeTempDir("colmap_kapture");
  WriteColmapModel(dir, m, ColmapFormat::kBinary);
  const Kapture back = KaptureFromColmapModel(ReadColmapModel(dir));
  ASSERT_EQ(back.records_camera.size(), 1u);
  const auto back_pose = back.CamFromWorld(back.records_camera[0]);
  ASSERT_TRUE(back_pose.has_value());
  EXPECT_LT(back_pose->rotation.angularDistance(pose.rotation), 1e-12);
  EXPECT_LT((back_pose->translation - pose.translation).norm(), 1e-12);
  const Camera& back_cam = back.sensors.at(back.records_camera[0].sensor_id).camera;
  for (size_t i = 0; i < cam.params.size(); ++i) EXPECT_NEAR(back_cam.params[i], cam.params[i], 1e-12);
}

TEST(ColmapModel, PoseConventionsTumKaptureColmapAgree) {
  // A camera at centre c in the world, looking along world +x (TUM world_from_cam).
  const Eigen::Vector3d center(1.5, -0.25, 2.0);
  const Eigen::Quaterniond world_from_cam_q(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()));
  const Rigid3d from_tum = CamFromWorldFromTum(center.x(), center.y(), center.z(), world_from_cam_q.x(),
                                               world_from_cam_q.y(), world_from_cam_q.z(), world_from_cam_q.w());
  // A world point 2 m in front of the camera is at z = 2 in the camera.
  const Eigen::Vector3d point_in_world = center + world_from_cam_q * Eigen::Vector3d(0, 0, 2);
  EXPECT_NEAR((from_tum * point_in_world - Eigen::Vector3d(0, 0, 2)).norm(), 0, 1e-12);
  EXPECT_NEAR((CameraCenterInWorld(from_tum) - center).norm(), 0, 1e-12);
  // kapture stores cam_from_world, qw first: write and read back through kapture and COLMAP.
  Kapture k;
  k.sensors["cam0"] = {"cam0", "", "camera", Camera::Pinhole(10, 10, 5, 5, 4.5, 4.5)};
  k.trajectories[{0, "cam0"}] = from_tum;
  k.records_camera = {{0, "cam0", "a.png"}};
  const auto kdir = test::MakeTempDir("conv_k");
  WriteKapture(kdir, k);
  const Kapture kr = ReadKapture(kdir);
  const auto cdir = test::MakeTempDir("conv_c");
  WriteColmapModel(cdir, ColmapModelFromKapture(kr), ColmapFormat::kText);
  const Rigid3d from_colmap = ReadColmapModel(cdir).images.at(1).cam_from_world;
  EXPECT_NEAR((from_colmap * point_in_world - Eigen::Vector3d(0, 0, 2)).norm(), 0, 1e-12);
  // Back to TUM.
  double tum[7];
  CamFromWorldToTum(from_colmap, tum);
  EXPECT_NEAR((Eigen::Vector3d(tum[0], tum[1], tum[2]) - center).norm(), 0, 1e-12);
  const Eigen::Quaterniond q(tum[6], tum[3], tum[4], tum[5]);
  EXPECT_LT(q.angularDistance(world_from_cam_q), 1e-12);
}

}  // namespace
}  // namespace dnd
