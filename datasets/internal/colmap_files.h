#pragma once
// The three files of a COLMAP model (cameras, images, points3D), each in COLMAP 3.8's
// text and binary layouts (datasets/colmap_model.cc lists the binary one): readers
// that check every record and throw InputError naming the file (and the line or the
// record), and writers that return the file's content. Cross-file checks (images
// naming cameras, tracks naming 2D points) are ReadColmapModel's.
#include <cstdint>
#include <map>
#include <string>

#include "core/fs.h"
#include "datasets/colmap_model.h"

namespace dnd::internal {

std::map<uint32_t, ColmapCamera> ReadCamerasBinary(const fs::path& path);
std::map<uint32_t, ColmapCamera> ReadCamerasText(const fs::path& path);
std::string CamerasBinary(const std::map<uint32_t, ColmapCamera>& cameras);
std::string CamerasText(const std::map<uint32_t, ColmapCamera>& cameras);

std::map<uint32_t, ColmapImage> ReadImagesBinary(const fs::path& path);
std::map<uint32_t, ColmapImage> ReadImagesText(const fs::path& path);
std::string ImagesBinary(const std::map<uint32_t, ColmapImage>& images);
std::string ImagesText(const std::map<uint32_t, ColmapImage>& images);

std::map<uint64_t, ColmapPoint3D> ReadPointsBinary(const fs::path& path);
std::map<uint64_t, ColmapPoint3D> ReadPointsText(const fs::path& path);
std::string PointsBinary(const std::map<uint64_t, ColmapPoint3D>& points);
std::string PointsText(const std::map<uint64_t, ColmapPoint3D>& points);

}  // namespace dnd::internal
