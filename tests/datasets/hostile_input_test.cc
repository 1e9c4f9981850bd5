// Hostile input files for the dataset readers (issue 23): paths that leave their
// root. Each must be refused with InputError naming
// the file (and the line, for text), never read as if it were valid.
#include <gtest/gtest.h>

#include <fstream>
#include <string>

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

}  // namespace
}  // namespace dnd
