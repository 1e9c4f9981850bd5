// COLMAP model files as written by COLMAP 3.8 (Reconstruction::Write{Text,Binary}).
// Binary layout, little-endian:
//   cameras.bin   u64 n; n x {u32 camera_id, i32 model_id, u64 width, u64 height, f64 params[]}
//   images.bin    u64 n; n x {u32 image_id, f64 qvec[4] (w first), f64 tvec[3], u32 camera_id,
//                 char name[] '\0', u64 n2d, n2d x {f64 x, f64 y, u64 point3D_id}}
//   points3D.bin  u64 n; n x {u64 point3D_id, f64 xyz[3], u8 rgb[3], f64 error,
//                 u64 track_length, track_length x {u32 image_id, u32 point2D_idx}}
#include "datasets/colmap_model.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <set>

#include <fmt/format.h>

#include "core/error.h"
#include "datasets/internal/colmap_files.h"
#include "datasets/internal/text_parse.h"

namespace dnd {
namespace {

// Index of cx in COLMAP's parameter vector; cy follows it.
int PrincipalPointIndex(CameraModel model) {
  switch (model) {
    case CameraModel::kSimplePinhole:
    case CameraModel::kSimpleRadial:
    case CameraModel::kRadial:
      return 1;
    case CameraModel::kPinhole:
    case CameraModel::kOpenCV:
    case CameraModel::kFullOpenCV:
      return 2;
  }
  return 2;
}

// Cross-file consistency: images name existing cameras, tracks name existing images.
void CheckConsistent(const ColmapModel& model, const fs::path& dir) {
  for (const auto& [id, im] : model.images) {
    if (!model.cameras.count(im.camera_id)) {
      throw InputError((dir / "images").string(), 0,
                       fmt::format("image {} ('{}') names unknown camera {}", id, im.name, im.camera_id));
    }
  }
  for (const auto& [id, p] : model.points3D) {
    for (const auto& e : p.track) {
      auto it = model.images.find(e.image_id);
      if (it == model.images.end() || e.point2D_idx >= it->second.points2D.size()) {
        throw InputError((dir / "points3D").string(), 0,
                         fmt::format("point {} has a track element ({}, {}) that names no 2D point",
                                     id, e.image_id, e.point2D_idx));
      }
    }
  }
}

// Writes bytes atomically (temporary + rename), as WriteTextFile does for text.
void WriteBytesAtomically(const fs::path& path, const std::string& bytes) {
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    if (!out) throw InputError(path.string(), 0, "cannot write");
  }
  fs::rename(tmp, path);
}

}  // namespace

const ColmapImage* ColmapModel::FindImageByName(const std::string& name) const {
  for (const auto& [id, image] : images) {
    if (image.name == name) return &image;
  }
  return nullptr;
}

std::string ColmapFormatToString(ColmapFormat format) {
  return format == ColmapFormat::kText ? "text" : "binary";
}

ColmapFormat ColmapFormatFromString(const std::string& name) {
  if (name == "text" || name == "txt") return ColmapFormat::kText;
  if (name == "binary" || name == "bin") return ColmapFormat::kBinary;
  throw InputError(fmt::format("unknown COLMAP model format '{}' (text or binary)", name));
}

int ColmapModelId(CameraModel model) {
  switch (model) {
    case CameraModel::kSimplePinhole: return 0;
    case CameraModel::kPinhole: return 1;
    case CameraModel::kSimpleRadial: return 2;
    case CameraModel::kRadial: return 3;
    case CameraModel::kOpenCV: return 4;
    case CameraModel::kFullOpenCV: return 6;
  }
  throw InternalError("unhandled camera model");
}

CameraModel CameraModelFromColmapId(int model_id, const std::string& file) {
  switch (model_id) {
    case 0: return CameraModel::kSimplePinhole;
    case 1: return CameraModel::kPinhole;
    case 2: return CameraModel::kSimpleRadial;
    case 3: return CameraModel::kRadial;
    case 4: return CameraModel::kOpenCV;
    case 6: return CameraModel::kFullOpenCV;
    default:
      throw InputError(file, 0,
                       fmt::format("unsupported COLMAP camera model id {} (dnd supports "
                                   "SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV, FULL_OPENCV)",
                                   model_id));
  }
}

std::vector<double> ColmapParamsFromCamera(const Camera& camera) {
  std::vector<double> params = camera.params;
  const int i = PrincipalPointIndex(camera.model);
  if (static_cast<int>(params.size()) > i + 1) {
    params[i] += 0.5;
    params[i + 1] += 0.5;
  }
  return params;
}

Camera CameraFromColmapParams(CameraModel model, int width, int height,
                              const std::vector<double>& colmap_params) {
  std::vector<double> params = colmap_params;
  const int i = PrincipalPointIndex(model);
  if (static_cast<int>(params.size()) != CameraModelNumParams(model)) {
    throw InputError(fmt::format("{} takes {} parameters, got {}", CameraModelToString(model),
                                 CameraModelNumParams(model), params.size()));
  }
  params[i] -= 0.5;
  params[i + 1] -= 0.5;
  Camera camera;
  camera.model = model;
  camera.width = width;
  camera.height = height;
  camera.params = std::move(params);
  return camera;
}

Eigen::Vector2d ColmapPixelFromDnd(const Eigen::Vector2d& pixel) {
  return pixel + Eigen::Vector2d(0.5, 0.5);
}

Eigen::Vector2d DndPixelFromColmap(const Eigen::Vector2d& colmap_pixel) {
  return colmap_pixel - Eigen::Vector2d(0.5, 0.5);
}

ColmapModel ReadColmapModel(const fs::path& dir) {
  if (!fs::is_directory(dir)) throw InputError(dir.string(), 0, "COLMAP model folder not found");
  ColmapModel model;
  auto pick = [&](const std::string& stem, bool required) -> std::pair<fs::path, bool> {
    const fs::path bin = dir / (stem + ".bin");
    const fs::path txt = dir / (stem + ".txt");
    if (fs::is_regular_file(bin)) return {bin, true};
    if (fs::is_regular_file(txt)) return {txt, false};
    if (required) {
      throw InputError((dir / (stem + ".bin")).string(), 0,
                       fmt::format("missing (neither {0}.bin nor {0}.txt exists)", stem));
    }
    return {fs::path(), false};
  };
  auto [cameras_path, cameras_bin] = pick("cameras", true);
  model.cameras = cameras_bin ? internal::ReadCamerasBinary(cameras_path) : internal::ReadCamerasText(cameras_path);
  auto [images_path, images_bin] = pick("images", true);
  model.images = images_bin ? internal::ReadImagesBinary(images_path) : internal::ReadImagesText(images_path);
  auto [points_path, points_bin] = pick("points3D", false);
  if (!points_path.empty()) {
    model.points3D = points_bin ? internal::ReadPointsBinary(points_path) : internal::ReadPointsText(points_path);
  }
  CheckConsistent(model, dir);
  return model;
}

void WriteColmapModel(const fs::path& dir, const ColmapModel& model, ColmapFormat format) {
  for (const auto& [id, im] : model.images) {
    if (!model.cameras.count(im.camera_id)) {
      throw InputError(fmt::format("COLMAP image {} ('{}') names unknown camera {}", id, im.name,
                                   im.camera_id));
    }
  }
  fs::create_directories(dir);
  if (format == ColmapFormat::kText) {
    WriteTextFile(dir / "cameras.txt", internal::CamerasText(model.cameras));
    WriteTextFile(dir / "images.txt", internal::ImagesText(model.images));
    WriteTextFile(dir / "points3D.txt", internal::PointsText(model.points3D));
  } else {
    WriteBytesAtomically(dir / "cameras.bin", internal::CamerasBinary(model.cameras));
    WriteBytesAtomically(dir / "images.bin", internal::ImagesBinary(model.images));
    WriteBytesAtomically(dir / "points3D.bin", internal::PointsBinary(model.points3D));
  }
}

ColmapModel ColmapModelFromKapture(const Kapture& kapture, bool skip_unposed, KaptureColmapIds* ids) {
  ColmapModel model;
  KaptureColmapIds local;
  uint32_t next_camera = 1;
  for (const auto& [id, sensor] : kapture.sensors) {
    if (sensor.type != "camera") continue;
    const uint32_t camera_id = next_camera++;
    local.camera_id_of_sensor[id] = camera_id;
    model.cameras[camera_id] = ColmapCamera{camera_id, sensor.camera};
  }
  uint32_t next_image = 1;
  for (const auto& record : kapture.records_camera) {
    const std::optional<Rigid3d> pose = kapture.CamFromWorld(record);
    if (!pose) {
      if (skip_unposed) continue;
      throw InputError(fmt::format("image '{}' (timestamp {}, sensor {}) has no pose in trajectories.txt",
                                   record.path, record.timestamp, record.sensor_id));
    }
    if (local.image_id_of_name.count(record.path)) {
      throw InputError(fmt::format("image '{}' is recorded twice", record.path));
    }
    ColmapImage image;
    image.image_id = next_image++;
    image.camera_id = local.camera_id_of_sensor.at(record.sensor_id);
    image.name = record.path;
    image.cam_from_world = *pose;
    local.image_id_of_name[record.path] = image.image_id;
    model.images[image.image_id] = std::move(image);
  }
  if (ids) *ids = std::move(local);
  return model;
}

Kapture KaptureFromColmapModel(const ColmapModel& model) {
  Kapture kapture;
  for (const auto& [id, cam] : model.cameras) {
    KaptureSensor sensor;
    sensor.id = fmt::format("cam{}", id);
    sensor.name = sensor.id;
    sensor.type = "camera";
    sensor.camera = cam.camera;
    kapture.sensors[sensor.id] = sensor;
  }
  for (const auto& [id, im] : model.images) {
    const std::string sensor_id = fmt::format("cam{}", im.camera_id);
    if (!kapture.sensors.count(sensor_id)) {
      throw InputError(fmt::format("COLMAP image {} names unknown camera {}", id, im.camera_id));
    }
    // Models built in code bypass the readers' check; the name becomes a record path.
    internal::CheckPathInsideRoot(im.name, fmt::format("COLMAP image {} name", id), "", 0);
    kapture.trajectories[{static_cast<int64_t>(id), sensor_id}] = im.cam_from_world;
    kapture.records_camera.push_back({static_cast<int64_t>(id), sensor_id, im.name});
  }
  return kapture;
}

}  // namespace dnd
