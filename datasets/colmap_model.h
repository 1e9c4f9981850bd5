#pragma once
// COLMAP sparse model reader and writer, text (cameras.txt, images.txt,
// points3D.txt) and binary (cameras.bin, images.bin, points3D.bin), byte-compatible
// with COLMAP 3.8 (src/colmap/base/reconstruction.cc), plus conversions between a
// kapture dataset and a COLMAP model.
//
// Pixel convention: COLMAP puts the centre of the top-left pixel at (0.5, 0.5),
// dnd (OpenCV) at (0, 0). The conversion happens here and only here: on reading,
// 0.5 is subtracted from the principal point (cx, cy) and from every 2D point; on
// writing, 0.5 is added. A ColmapModel in memory therefore always holds dnd's
// convention, like every other Camera in dnd.
//
// Poses: COLMAP stores cam_from_world with qw first, as kapture does, so
// Rigid3d values pass through unchanged.
#include <cstdint>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/camera.h"
#include "core/fs.h"
#include "core/rigid3.h"
#include "datasets/kapture.h"

namespace dnd {

// COLMAP's point3D id for "no 3D point" in the binary format (uint64 max); the text
// format writes it as -1.
inline constexpr uint64_t kColmapInvalidPoint3DId = std::numeric_limits<uint64_t>::max();

struct ColmapCamera {
  uint32_t camera_id = 0;
  Camera camera;  // dnd pixel convention (cx, cy already shifted by -0.5)
};

struct ColmapImage {
  uint32_t image_id = 0;
  uint32_t camera_id = 0;
  std::string name;  // path relative to COLMAP's --image_path
  Rigid3d cam_from_world;
  std::vector<Eigen::Vector2d> points2D;  // dnd pixel convention (COLMAP's - 0.5)
  std::vector<uint64_t> point3D_ids;      // one per point2D; kColmapInvalidPoint3DId = none
};

struct ColmapTrackElement {
  uint32_t image_id = 0;
  uint32_t point2D_idx = 0;
};

struct ColmapPoint3D {
  uint64_t point3D_id = 0;
  Eigen::Vector3d point_in_world = Eigen::Vector3d::Zero();
  Eigen::Matrix<uint8_t, 3, 1> color = Eigen::Matrix<uint8_t, 3, 1>::Zero();  // RGB
  double error = 0.0;  // mean reprojection error, pixels (COLMAP's; -1 = unknown)
  std::vector<ColmapTrackElement> track;
};

struct ColmapModel {
  std::map<uint32_t, ColmapCamera> cameras;
  std::map<uint32_t, ColmapImage> images;
  std::map<uint64_t, ColmapPoint3D> points3D;

  // The image with this name, nullptr when absent (linear scan).
  const ColmapImage* FindImageByName(const std::string& name) const;
};

enum class ColmapFormat { kText, kBinary };
std::string ColmapFormatToString(ColmapFormat format);        // "text" | "binary"
ColmapFormat ColmapFormatFromString(const std::string& name);  // throws InputError

// COLMAP's numeric model ids (SIMPLE_PINHOLE 0, PINHOLE 1, SIMPLE_RADIAL 2,
// RADIAL 3, OPENCV 4, FULL_OPENCV 6). FromId throws InputError(file) for ids of
// models dnd does not support (fisheye, FOV, ...).
int ColmapModelId(CameraModel model);
CameraModel CameraModelFromColmapId(int model_id, const std::string& file = "");

// Camera <-> COLMAP parameter vector (COLMAP's order and pixel convention: the
// principal point is shifted by +0.5 going to COLMAP, -0.5 coming back).
std::vector<double> ColmapParamsFromCamera(const Camera& camera);
Camera CameraFromColmapParams(CameraModel model, int width, int height,
                              const std::vector<double>& colmap_params);
// 2D points: colmap = dnd + 0.5.
Eigen::Vector2d ColmapPixelFromDnd(const Eigen::Vector2d& pixel);
Eigen::Vector2d DndPixelFromColmap(const Eigen::Vector2d& colmap_pixel);

// Reads a model folder. Binary files win when both *.bin and *.txt exist (as in
// COLMAP). points3D is optional (an empty model for point_triangulator has none).
// Throws InputError naming the file (and line, for text) on missing or malformed input.
ColmapModel ReadColmapModel(const fs::path& dir);
// Writes cameras/images/points3D in the given format into `dir` (created if
// needed); each file is written atomically. Throws InputError if a camera id
// referenced by an image is missing.
void WriteColmapModel(const fs::path& dir, const ColmapModel& model, ColmapFormat format);

// ----- kapture <-> COLMAP -----
// How kapture sensors and records map onto COLMAP ids. Camera ids are given to
// kapture camera sensors in sensor-id order (1, 2, ...); image ids to camera
// records in records_camera order (1, 2, ...). The COLMAP image name is the kapture
// record path, so COLMAP's --image_path is RecordsDataDir(kapture root).
struct KaptureColmapIds {
  std::map<std::string, uint32_t> camera_id_of_sensor;
  std::map<std::string, uint32_t> image_id_of_name;  // image path -> image id
};

// Builds a COLMAP model (cameras + images, no 2D/3D points) from a kapture with
// poses: the input of point_triangulator with known poses. Records without a pose
// are skipped when `skip_unposed` is true, otherwise throw InputError. `ids` is
// filled when non-null.
ColmapModel ColmapModelFromKapture(const Kapture& kapture, bool skip_unposed = true,
                                   KaptureColmapIds* ids = nullptr);

// Builds a kapture (camera sensors "cam<camera_id>", one trajectory and one
// records_camera entry per image, timestamp = image id) from a COLMAP model. 3D
// points are not carried (kapture has no place for them here).
Kapture KaptureFromColmapModel(const ColmapModel& model);

}  // namespace dnd
