// COLMAP model files in the text layout (COLMAP's "# ..." headers, one record per
// line; an image's 2D points on the line after it).
#include <cmath>
#include <set>

#include <fmt/format.h>

#include "core/error.h"
#include "datasets/internal/colmap_files.h"
#include "datasets/internal/text_parse.h"

namespace dnd::internal {

std::map<uint32_t, ColmapCamera> ReadCamerasText(const fs::path& path) {
  const std::string file = path.string();
  std::map<uint32_t, ColmapCamera> cameras;
  for (const auto& line : DataLines(ReadTextFile(path))) {
    const auto f = SplitSpace(line.text);
    if (f.size() < 5) {
      throw InputError(file, line.number, "expected 'CAMERA_ID MODEL WIDTH HEIGHT PARAMS...'");
    }
    ColmapCamera cam;
    const int64_t id = ParseInt64(f[0], "camera id", file, line.number);
    if (id < 0 || id > UINT32_MAX) throw InputError(file, line.number, "camera id out of range");
    cam.camera_id = static_cast<uint32_t>(id);
    CameraModel model;
    try {
      model = CameraModelFromString(f[1]);
    } catch (const InputError& e) {
      throw InputError(file, line.number, e.what());
    }
    const int64_t width = ParseInt64(f[2], "width", file, line.number);
    const int64_t height = ParseInt64(f[3], "height", file, line.number);
    if (width <= 0 || height <= 0 || width > (1 << 20) || height > (1 << 20)) {
      throw InputError(file, line.number, fmt::format("invalid size {}x{}", width, height));
    }
    std::vector<double> params;
    for (size_t i = 4; i < f.size(); ++i) params.push_back(ParseDouble(f[i], "parameter", file, line.number));
    if (static_cast<int>(params.size()) != CameraModelNumParams(model)) {
      throw InputError(file, line.number,
                       fmt::format("{} takes {} parameters, found {}", f[1],
                                   CameraModelNumParams(model), params.size()));
    }
    cam.camera = CameraFromColmapParams(model, static_cast<int>(width), static_cast<int>(height),
                                        params);
    try {
      cam.camera.Validate(fmt::format("camera {}", cam.camera_id));
    } catch (const InputError& e) {
      throw InputError(file, line.number, e.what());
    }
    if (!cameras.emplace(cam.camera_id, cam).second) {
      throw InputError(file, line.number, fmt::format("duplicate camera id {}", cam.camera_id));
    }
  }
  return cameras;
}

std::string CamerasText(const std::map<uint32_t, ColmapCamera>& cameras) {
  std::string out =
      "# Camera list with one line of data per camera:\n"
      "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n";
  out += fmt::format("# Number of cameras: {}\n", cameras.size());
  for (const auto& [id, cam] : cameras) {
    out += fmt::format("{} {} {} {}", id, CameraModelToString(cam.camera.model), cam.camera.width,
                       cam.camera.height);
    for (double p : ColmapParamsFromCamera(cam.camera)) out += " " + FormatDouble(p);
    out += "\n";
  }
  return out;
}

std::map<uint32_t, ColmapImage> ReadImagesText(const fs::path& path) {
  // Two lines per image; the second (points) may be empty, so empty lines cannot
  // be dropped: walk all lines, skipping only comments between images.
  const std::string file = path.string();
  const std::string content = ReadTextFile(path);
  std::vector<std::string> raw;
  {
    size_t pos = 0;
    while (pos <= content.size()) {
      size_t end = content.find('\n', pos);
      if (end == std::string::npos) end = content.size();
      raw.push_back(internal::Trim(content.substr(pos, end - pos)));
      pos = end + 1;
    }
  }
  std::map<uint32_t, ColmapImage> images;
  for (size_t i = 0; i < raw.size(); ++i) {
    const std::string& text = raw[i];
    const int number = static_cast<int>(i) + 1;
    if (text.empty() || text[0] == '#') continue;
    const auto f = SplitSpace(text);
    if (f.size() != 10) {
      throw InputError(file, number,
                       "expected 'IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME' (names without spaces)");
    }
    ColmapImage image;
    const int64_t id = ParseInt64(f[0], "image id", file, number);
    const int64_t cam_id = ParseInt64(f[8], "camera id", file, number);
    if (id < 0 || id > UINT32_MAX || cam_id < 0 || cam_id > UINT32_MAX) {
      throw InputError(file, number, "id out of range");
    }
    image.image_id = static_cast<uint32_t>(id);
    image.camera_id = static_cast<uint32_t>(cam_id);
    double v[7];
    static const char* names[7] = {"qw", "qx", "qy", "qz", "tx", "ty", "tz"};
    for (int k = 0; k < 7; ++k) v[k] = ParseDouble(f[1 + k], names[k], file, number);
    internal::CheckPose(v, file, number);
    image.cam_from_world = CamFromWorldFromKapture(v[0], v[1], v[2], v[3], v[4], v[5], v[6]);
    image.name = f[9];
    // The name is joined to the image folder (and to --out by dnd import colmap).
    internal::CheckPathInsideRoot(image.name, "image name", file, number);
    // Points line (may be empty or missing at the end of the file).
    if (i + 1 < raw.size()) {
      ++i;
      const int pnumber = static_cast<int>(i) + 1;
      const auto p = SplitSpace(raw[i]);
      if (p.size() % 3 != 0) {
        throw InputError(file, pnumber, "expected triplets 'X Y POINT3D_ID' on the points line");
      }
      for (size_t k = 0; k < p.size(); k += 3) {
        const double x = ParseDouble(p[k], "x", file, pnumber);
        const double y = ParseDouble(p[k + 1], "y", file, pnumber);
        internal::CheckCoordinate(x, "x", file, pnumber);
        internal::CheckCoordinate(y, "y", file, pnumber);
        const int64_t pid = ParseInt64(p[k + 2], "point3D id", file, pnumber);
        if (pid < -1) throw InputError(file, pnumber, "point3D id < -1");
        image.points2D.push_back(DndPixelFromColmap({x, y}));
        image.point3D_ids.push_back(pid == -1 ? kColmapInvalidPoint3DId
                                              : static_cast<uint64_t>(pid));
      }
    }
    if (!images.emplace(image.image_id, std::move(image)).second) {
      throw InputError(file, number, "duplicate image id");
    }
  }
  return images;
}

std::string ImagesText(const std::map<uint32_t, ColmapImage>& images) {
  size_t observations = 0;
  for (const auto& [id, im] : images) {
    for (uint64_t pid : im.point3D_ids) observations += pid != kColmapInvalidPoint3DId;
  }
  std::string out =
      "# Image list with two lines of data per image:\n"
      "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
      "#   POINTS2D[] as (X, Y, POINT3D_ID)\n";
  out += fmt::format("# Number of images: {}, mean observations per image: {}\n", images.size(),
                     images.empty() ? 0.0 : double(observations) / images.size());
  for (const auto& [id, im] : images) {
    if (im.points2D.size() != im.point3D_ids.size()) {
      throw InternalError(fmt::format("image {}: points2D and point3D_ids differ in size", id));
    }
    if (im.name.find_first_of(" \t\n") != std::string::npos) {
      throw InputError(fmt::format("COLMAP text format cannot hold image name with spaces: '{}'", im.name));
    }
    const auto& q = im.cam_from_world.rotation;
    const auto& t = im.cam_from_world.translation;
    out += fmt::format("{} {} {} {} {} {} {} {} {} {}\n", id, FormatDouble(q.w()), FormatDouble(q.x()),
                       FormatDouble(q.y()), FormatDouble(q.z()), FormatDouble(t.x()),
                       FormatDouble(t.y()), FormatDouble(t.z()), im.camera_id, im.name);
    std::string points;
    for (size_t k = 0; k < im.points2D.size(); ++k) {
      const Eigen::Vector2d c = ColmapPixelFromDnd(im.points2D[k]);
      if (k) points += " ";
      const uint64_t pid = im.point3D_ids[k];
      points += fmt::format("{} {} {}", FormatDouble(c.x()), FormatDouble(c.y()),
                            pid == kColmapInvalidPoint3DId ? std::string("-1") : std::to_string(pid));
    }
    out += points + "\n";
  }
  return out;
}

std::map<uint64_t, ColmapPoint3D> ReadPointsText(const fs::path& path) {
  const std::string file = path.string();
  std::map<uint64_t, ColmapPoint3D> points;
  for (const auto& line : DataLines(ReadTextFile(path))) {
    const auto f = SplitSpace(line.text);
    if (f.size() < 8 || (f.size() - 8) % 2 != 0) {
      throw InputError(file, line.number,
                       "expected 'POINT3D_ID X Y Z R G B ERROR (IMAGE_ID POINT2D_IDX)...'");
    }
    ColmapPoint3D p;
    const int64_t id = ParseInt64(f[0], "point3D id", file, line.number);
    if (id < 0) throw InputError(file, line.number, "negative point3D id");
    p.point3D_id = static_cast<uint64_t>(id);
    for (int k = 0; k < 3; ++k) {
      p.point_in_world[k] = ParseDouble(f[1 + k], "coordinate", file, line.number);
      internal::CheckCoordinate(p.point_in_world[k], "coordinate", file, line.number);
    }
    for (int k = 0; k < 3; ++k) {
      const int64_t c = ParseInt64(f[4 + k], "colour", file, line.number);
      if (c < 0 || c > 255) throw InputError(file, line.number, "colour outside 0..255");
      p.color[k] = static_cast<uint8_t>(c);
    }
    p.error = ParseDouble(f[7], "error", file, line.number);
    for (size_t k = 8; k < f.size(); k += 2) {
      const int64_t im = ParseInt64(f[k], "image id", file, line.number);
      const int64_t idx = ParseInt64(f[k + 1], "point2D index", file, line.number);
      if (im < 0 || im > UINT32_MAX || idx < 0 || idx > UINT32_MAX) {
        throw InputError(file, line.number, "track element out of range");
      }
      p.track.push_back({static_cast<uint32_t>(im), static_cast<uint32_t>(idx)});
    }
    if (!points.emplace(p.point3D_id, std::move(p)).second) {
      throw InputError(file, line.number, "duplicate point3D id");
    }
  }
  return points;
}

std::string PointsText(const std::map<uint64_t, ColmapPoint3D>& points) {
  double mean_track = 0;
  for (const auto& [id, p] : points) mean_track += p.track.size();
  std::string out =
      "# 3D point list with one line of data per point:\n"
      "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n";
  out += fmt::format("# Number of points: {}, mean track length: {}\n", points.size(),
                     points.empty() ? 0.0 : mean_track / points.size());
  for (const auto& [id, p] : points) {
    out += fmt::format("{} {} {} {} {} {} {} {}", id, FormatDouble(p.point_in_world.x()),
                       FormatDouble(p.point_in_world.y()), FormatDouble(p.point_in_world.z()),
                       int(p.color[0]), int(p.color[1]), int(p.color[2]), FormatDouble(p.error));
    for (const auto& e : p.track) out += fmt::format(" {} {}", e.image_id, e.point2D_idx);
    out += "\n";
  }
  return out;
}

}  // namespace dnd::internal
