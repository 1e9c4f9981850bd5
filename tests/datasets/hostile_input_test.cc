// Hostile input files for the dataset readers (issue 23): paths that leave their
// root, non-finite or absurd numbers. Each must be refused with InputError naming
// the file (and the line, for text), never read as if it were valid.
#include <gtest/gtest.h>

#include <fstream>
#include <limits>
#include <string>
#include <utility>

#include "core/error.h"
#include "datasets/colmap_model.h"
#include "datasets/kapture.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

// A COLMAP text model with one camera and one image called `name`.
void WriteTextModel(const fs::path& dir, const std::string& name, const std::string& pose = "1 0 0 0 0 0 0") {
  fs::create_directories(dir);
  std::ofstream(dir / "cameras.txt") << "# cameras\n1 PINHOLE 64 48 50 50 32 24\n";
  std::ofstream(dir / "images.txt") << "# images\n# two lines each\n7 " << pose << " 1 " << name << "\n\n";
}

// Runs `read` and expects an InputError whose message holds `where` and `what`.
template <typename F>
void ExpectInputError(F read, const std::string& where, const std::string& what) {
  try {
    read();
    ADD_FAILURE() << "no InputError; expected one at " << where;
  } catch (const InputError& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find(where), std::string::npos) << message;
    EXPECT_NE(message.find(what), std::string::npos) << message;
  }
}

TEST(HostileColmap, ImageNameLeavingTheImageFolderIsRefusedAtItsLine) {
  for (const std::string name : {"../../../../x.png", "rgb/../../x.png", "/tmp/x.png", "rgb/", "."}) {
    SCOPED_TRACE(name);
    const auto dir = test::MakeTempDir("colmap_escape");
    WriteTextModel(dir, name);
    ExpectInputError([&] { ReadColmapModel(dir); }, "images.txt:3", "image name");
  }
  // Names inside the folder, also with "." parts, still read.
  const auto dir = test::MakeTempDir("colmap_inside");
  WriteTextModel(dir, "./rgb/./a..b.png");
  EXPECT_EQ(ReadColmapModel(dir).images.at(7).name, "./rgb/./a..b.png");
}

TEST(HostileColmap, BinaryImageNameLeavingTheImageFolderIsRefused) {
  const auto dir = test::MakeTempDir("colmap_escape_bin");
  ColmapModel model;
  model.cameras[1] = {1, Camera::FromModel("PINHOLE", 64, 48, {50, 50, 32, 24})};
  model.images[3] = {3, 1, "../../x.png", Rigid3d(), {}, {}};
  WriteColmapModel(dir, model, ColmapFormat::kBinary);
  ExpectInputError([&] { ReadColmapModel(dir); }, "images.bin", "'../../x.png'");
  // A model assembled in code is checked where it turns into kapture record paths.
  ExpectInputError([&] { KaptureFromColmapModel(model); }, "COLMAP image 3 name", "'../../x.png'");
}

TEST(HostileKapture, RecordPathLeavingRecordsDataIsRefusedAtItsLine) {
  for (const std::string path : {"../x.png", "a/../../x.png", "/etc/passwd", "a/"}) {
    SCOPED_TRACE(path);
    const auto dir = test::MakeTempDir("kapture_escape");
    fs::create_directories(dir / "sensors");
    std::ofstream(dir / "sensors" / "sensors.txt") << "cam0, c, camera, PINHOLE, 64, 48, 50, 50, 32, 24\n";
    std::ofstream(dir / "sensors" / "records_camera.txt") << "# t, d, p\n1, cam0, " << path << "\n";
    ExpectInputError([&] { ReadKapture(dir); }, "records_camera.txt:2", "record path");
  }
}

// A kapture folder with one camera and the given trajectories.txt body.
fs::path KaptureWithTrajectories(const std::string& trajectories) {
  const auto dir = test::MakeTempDir("kapture_poses");
  fs::create_directories(dir / "sensors");
  std::ofstream(dir / "sensors" / "sensors.txt") << "cam0, c, camera, PINHOLE, 64, 48, 50, 50, 32, 24\n";
  std::ofstream(dir / "sensors" / "trajectories.txt") << "# t, d, pose\n" << trajectories;
  return dir;
}

TEST(HostileKapture, NonFiniteHugeOrZeroPosesAreRefusedAtTheirLine) {
  const std::string good = "1, cam0, 1, 0, 0, 0, 0.5, 0, 2\n";
  const std::pair<std::string, std::string> bad[] = {
      {"2, cam0, 1, 0, 0, 0, 1e300, 0, 0\n", "tx"},  // finite, but inf once stored as float
      {"2, cam0, 1, 0, 0, 0, 0, -2e8, 0\n", "ty"},
      {"2, cam0, nan, 0, 0, 0, 0, 0, 0\n", "qw"},
      {"2, cam0, 1, 0, 0, 0, 0, 0, inf\n", "tz"},
      {"2, cam0, 0, 0, 0, 0, 0, 0, 0\n", "zero norm"},
      {"2, cam0, 1e300, 1e300, 0, 0, 0, 0, 0\n", "quaternion"},  // the norm overflows
      {"2, cam0, 1e-200, 0, 0, 0, 0, 0, 0\n", "zero norm"},      // the norm underflows
  };
  for (const auto& [line, what] : bad) {
    SCOPED_TRACE(line);
    const fs::path dir = KaptureWithTrajectories(good + line);
    ExpectInputError([&] { ReadKapture(dir); }, "trajectories.txt:3", what);
    // The stand-alone reader (dnd depth --poses) applies the same checks.
    ExpectInputError([&] { ReadKaptureTrajectories(dir / "sensors" / "trajectories.txt"); },
                     "trajectories.txt:3", what);
  }
  const fs::path dir = KaptureWithTrajectories(good);
  EXPECT_EQ(ReadKaptureTrajectories(dir / "sensors" / "trajectories.txt").size(), 1u);
  EXPECT_EQ(ReadKapture(dir).trajectories.size(), 1u);
}

TEST(HostileKapture, StandAloneTrajectoriesNeedNoSensorsButAWellFormedFile) {
  const auto dir = test::MakeTempDir("trajectories_file");
  std::ofstream(dir / "est.txt") << "# est\n5, cam9, 1, 0, 0, 0, 1, 2, 3\n5, cam9, 1, 0, 0, 0, 1, 2, 3\n";
  ExpectInputError([&] { ReadKaptureTrajectories(dir / "est.txt"); }, "est.txt:3", "duplicate");
  ExpectInputError([&] { ReadKaptureTrajectories(dir / "absent.txt"); }, "absent.txt", "not found");
}

TEST(HostileColmap, NonFiniteOrHugeTextValuesAreRefusedAtTheirLine) {
  {
    const auto dir = test::MakeTempDir("colmap_pose");
    WriteTextModel(dir, "a.png", "1 0 0 0 1e300 0 0");
    ExpectInputError([&] { ReadColmapModel(dir); }, "images.txt:3", "tx");
  }
  {
    const auto dir = test::MakeTempDir("colmap_zero_q");
    WriteTextModel(dir, "a.png", "0 0 0 0 0 0 0");
    ExpectInputError([&] { ReadColmapModel(dir); }, "images.txt:3", "zero norm");
  }
  {
    const auto dir = test::MakeTempDir("colmap_point");
    WriteTextModel(dir, "a.png");
    std::ofstream(dir / "points3D.txt") << "# p\n1 0 0 1 1 2 3 0.5\n2 0 1e200 1 1 2 3 0.5\n";
    ExpectInputError([&] { ReadColmapModel(dir); }, "points3D.txt:3", "coordinate");
  }
  {
    const auto dir = test::MakeTempDir("colmap_focal");
    WriteTextModel(dir, "a.png");
    std::ofstream(dir / "cameras.txt") << "1 PINHOLE 64 48 0 50 32 24\n";
    ExpectInputError([&] { ReadColmapModel(dir); }, "cameras.txt:1", "focal");
  }
}

TEST(HostileColmap, NonFiniteBinaryValuesAreRefusedNamingTheRecord) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const auto dir = test::MakeTempDir("colmap_nan_bin");
  ColmapModel model;
  model.cameras[1] = {1, Camera::FromModel("PINHOLE", 64, 48, {50, 50, 32, 24})};
  model.images[3] = {3, 1, "a.png", Rigid3d(), {{1, 2}}, {kColmapInvalidPoint3DId}};
  model.points3D[8] = {8, Eigen::Vector3d(0, 0, 1), {}, 0.5, {{3, 0}}};
  WriteColmapModel(dir, model, ColmapFormat::kBinary);
  ASSERT_NO_THROW(ReadColmapModel(dir));

  ColmapModel bad = model;
  bad.points3D[8].point_in_world.y() = std::numeric_limits<double>::infinity();
  WriteColmapModel(dir, bad, ColmapFormat::kBinary);
  ExpectInputError([&] { ReadColmapModel(dir); }, "points3D.bin", "point3D 8");

  bad = model;
  bad.images[3].cam_from_world.translation.x() = nan;
  WriteColmapModel(dir, bad, ColmapFormat::kBinary);
  ExpectInputError([&] { ReadColmapModel(dir); }, "images.bin", "image 3");

  bad = model;
  bad.images[3].points2D[0].x() = nan;
  WriteColmapModel(dir, bad, ColmapFormat::kBinary);
  ExpectInputError([&] { ReadColmapModel(dir); }, "images.bin", "image 3 point2D 0");

  bad = model;
  bad.cameras[1].camera.params[0] = nan;
  WriteColmapModel(dir, bad, ColmapFormat::kBinary);
  ExpectInputError([&] { ReadColmapModel(dir); }, "cameras.bin", "camera 1");
}

}  // namespace
}  // namespace dnd
