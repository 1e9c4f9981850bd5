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
#include "datasets/internal/text_parse.h"

namespace dnd {
namespace {

using internal::DataLines;
using internal::FormatDouble;
using internal::ParseDouble;
using internal::ParseInt64;
using internal::SplitSpace;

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

// ---- binary helpers ----
class BinaryReader {
 public:
  explicit BinaryReader(const fs::path& path) : file_(path.string()) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw InputError(file_, 0, "cannot open");
    data_.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  template <typename T>
  T Read() {
    Need(sizeof(T));
    T value;
    std::memcpy(&value, data_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return value;
  }
  std::string ReadString() {
    const size_t end = data_.find('\0', pos_);
    if (end == std::string::npos) throw InputError(file_, 0, "truncated (unterminated name)");
    std::string s = data_.substr(pos_, end - pos_);
    pos_ = end + 1;
    return s;
  }
  // Guards counts read from the file before allocating.
  void NeedCount(uint64_t count, size_t min_bytes_each) {
    if (min_bytes_each > 0 && count > (data_.size() - pos_) / min_bytes_each) {
      throw InputError(file_, 0, fmt::format("truncated or corrupt (count {} too large)", count));
    }
  }
  bool AtEnd() const { return pos_ == data_.size(); }
  const std::string& file() const { return file_; }

 private:
  void Need(size_t n) {
    if (pos_ + n > data_.size()) throw InputError(file_, 0, "truncated");
  }
  std::string file_;
  std::string data_;
  size_t pos_ = 0;
};

class BinaryWriter {
 public:
  template <typename T>
  void Write(T value) {
    data_.append(reinterpret_cast<const char*>(&value), sizeof(T));
  }
  void WriteString(const std::string& s) {
    data_ += s;
    data_.push_back('\0');
  }
  const std::string& data() const { return data_; }

 private:
  std::string data_;
};

// Binary files have no lines: a failed check names the record instead. `check`
// throws InputError without a file (the shared checks of internal/text_parse.h
// called with file ""); the file is added here.
template <typename F>
void CheckRecord(const std::string& file, const std::string& record, F check) {
  try {
    check();
  } catch (const InputError& e) {
    throw InputError(file, 0, record + ": " + e.what());
  }
}

void ExpectEnd(const BinaryReader& reader) {
  if (!reader.AtEnd()) throw InputError(reader.file(), 0, "trailing bytes after the last record");
}

// ---- cameras ----
std::map<uint32_t, ColmapCamera> ReadCamerasBinary(const fs::path& path) {
  BinaryReader r(path);
  std::map<uint32_t, ColmapCamera> cameras;
  const uint64_t n = r.Read<uint64_t>();
  r.NeedCount(n, 24);
  for (uint64_t i = 0; i < n; ++i) {
    ColmapCamera cam;
    cam.camera_id = r.Read<uint32_t>();
    const CameraModel model = CameraModelFromColmapId(r.Read<int32_t>(), r.file());
    const uint64_t width = r.Read<uint64_t>();
    const uint64_t height = r.Read<uint64_t>();
    std::vector<double> params(CameraModelNumParams(model));
    for (double& p : params) p = r.Read<double>();
    if (width == 0 || height == 0 || width > (1u << 20) || height > (1u << 20)) {
      throw InputError(r.file(), 0, fmt::format("camera {}: invalid size {}x{}", cam.camera_id,
                                                width, height));
    }
    cam.camera = CameraFromColmapParams(model, static_cast<int>(width), static_cast<int>(height),
                                        params);
    // Non-finite or non-positive focal parameters divide every later projection.
    CheckRecord(r.file(), fmt::format("camera {}", cam.camera_id), [&] { cam.camera.Validate("camera"); });
    if (!cameras.emplace(cam.camera_id, cam).second) {
      throw InputError(r.file(), 0, fmt::format("duplicate camera id {}", cam.camera_id));
    }
  }
  ExpectEnd(r);
  return cameras;
}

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

std::string CamerasBinary(const std::map<uint32_t, ColmapCamera>& cameras) {
  BinaryWriter w;
  w.Write<uint64_t>(cameras.size());
  for (const auto& [id, cam] : cameras) {
    w.Write<uint32_t>(id);
    w.Write<int32_t>(ColmapModelId(cam.camera.model));
    w.Write<uint64_t>(cam.camera.width);
    w.Write<uint64_t>(cam.camera.height);
    for (double p : ColmapParamsFromCamera(cam.camera)) w.Write<double>(p);
  }
  return w.data();
}

// ---- images ----
std::map<uint32_t, ColmapImage> ReadImagesBinary(const fs::path& path) {
  BinaryReader r(path);
  std::map<uint32_t, ColmapImage> images;
  const uint64_t n = r.Read<uint64_t>();
  r.NeedCount(n, 4 + 56 + 4 + 1 + 8);
  for (uint64_t i = 0; i < n; ++i) {
    ColmapImage image;
    image.image_id = r.Read<uint32_t>();
    double q[4], t[3];
    for (double& v : q) v = r.Read<double>();
    for (double& v : t) v = r.Read<double>();
    const double qt[7] = {q[0], q[1], q[2], q[3], t[0], t[1], t[2]};
    CheckRecord(r.file(), fmt::format("image {}", image.image_id), [&] { internal::CheckPose(qt, "", 0); });
    image.cam_from_world = CamFromWorldFromKapture(q[0], q[1], q[2], q[3], t[0], t[1], t[2]);
    image.camera_id = r.Read<uint32_t>();
    image.name = r.ReadString();
    // The name is joined to the image folder (and to --out by dnd import colmap).
    internal::CheckPathInsideRoot(image.name, fmt::format("image {} name", image.image_id), r.file(), 0);
    const uint64_t n2d = r.Read<uint64_t>();
    r.NeedCount(n2d, 24);
    image.points2D.resize(n2d);
    image.point3D_ids.resize(n2d);
    for (uint64_t k = 0; k < n2d; ++k) {
      const double x = r.Read<double>();
      const double y = r.Read<double>();
      CheckRecord(r.file(), fmt::format("image {} point2D {}", image.image_id, k), [&] {
        internal::CheckCoordinate(x, "x", "", 0);
        internal::CheckCoordinate(y, "y", "", 0);
      });
      image.points2D[k] = DndPixelFromColmap({x, y});
      image.point3D_ids[k] = r.Read<uint64_t>();
    }
    if (!images.emplace(image.image_id, std::move(image)).second) {
      throw InputError(r.file(), 0, "duplicate image id");
    }
  }
  ExpectEnd(r);
  return images;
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

std::string ImagesBinary(const std::map<uint32_t, ColmapImage>& images) {
  BinaryWriter w;
  w.Write<uint64_t>(images.size());
  for (const auto& [id, im] : images) {
    if (im.points2D.size() != im.point3D_ids.size()) {
      throw InternalError(fmt::format("image {}: points2D and point3D_ids differ in size", id));
    }
    w.Write<uint32_t>(id);
    const auto& q = im.cam_from_world.rotation;
    const auto& t = im.cam_from_world.translation;
    for (double v : {q.w(), q.x(), q.y(), q.z(), t.x(), t.y(), t.z()}) w.Write<double>(v);
    w.Write<uint32_t>(im.camera_id);
    w.WriteString(im.name);
    w.Write<uint64_t>(im.points2D.size());
    for (size_t k = 0; k < im.points2D.size(); ++k) {
      const Eigen::Vector2d c = ColmapPixelFromDnd(im.points2D[k]);
      w.Write<double>(c.x());
      w.Write<double>(c.y());
      w.Write<uint64_t>(im.point3D_ids[k]);
    }
  }
  return w.data();
}

// ---- points3D ----
std::map<uint64_t, ColmapPoint3D> ReadPointsBinary(const fs::path& path) {
  BinaryReader r(path);
  std::map<uint64_t, ColmapPoint3D> points;
  const uint64_t n = r.Read<uint64_t>();
  r.NeedCount(n, 8 + 24 + 3 + 8 + 8);
  for (uint64_t i = 0; i < n; ++i) {
    ColmapPoint3D p;
    p.point3D_id = r.Read<uint64_t>();
    for (int k = 0; k < 3; ++k) p.point_in_world[k] = r.Read<double>();
    for (int k = 0; k < 3; ++k) p.color[k] = r.Read<uint8_t>();
    p.error = r.Read<double>();
    CheckRecord(r.file(), fmt::format("point3D {}", p.point3D_id), [&] {
      for (int k = 0; k < 3; ++k) internal::CheckCoordinate(p.point_in_world[k], "coordinate", "", 0);
      if (!std::isfinite(p.error)) throw InputError("error is not finite");
    });
    const uint64_t len = r.Read<uint64_t>();
    r.NeedCount(len, 8);
    p.track.resize(len);
    for (auto& e : p.track) {
      e.image_id = r.Read<uint32_t>();
      e.point2D_idx = r.Read<uint32_t>();
    }
    if (!points.emplace(p.point3D_id, std::move(p)).second) {
      throw InputError(r.file(), 0, "duplicate point3D id");
    }
  }
  ExpectEnd(r);
  return points;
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

std::string PointsBinary(const std::map<uint64_t, ColmapPoint3D>& points) {
  BinaryWriter w;
  w.Write<uint64_t>(points.size());
  for (const auto& [id, p] : points) {
    w.Write<uint64_t>(id);
    for (int k = 0; k < 3; ++k) w.Write<double>(p.point_in_world[k]);
    for (int k = 0; k < 3; ++k) w.Write<uint8_t>(p.color[k]);
    w.Write<double>(p.error);
    w.Write<uint64_t>(p.track.size());
    for (const auto& e : p.track) {
      w.Write<uint32_t>(e.image_id);
      w.Write<uint32_t>(e.point2D_idx);
    }
  }
  return w.data();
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
  model.cameras = cameras_bin ? ReadCamerasBinary(cameras_path) : ReadCamerasText(cameras_path);
  auto [images_path, images_bin] = pick("images", true);
  model.images = images_bin ? ReadImagesBinary(images_path) : ReadImagesText(images_path);
  auto [points_path, points_bin] = pick("points3D", false);
  if (!points_path.empty()) {
    model.points3D = points_bin ? ReadPointsBinary(points_path) : ReadPointsText(points_path);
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
    WriteTextFile(dir / "cameras.txt", CamerasText(model.cameras));
    WriteTextFile(dir / "images.txt", ImagesText(model.images));
    WriteTextFile(dir / "points3D.txt", PointsText(model.points3D));
  } else {
    WriteBytesAtomically(dir / "cameras.bin", CamerasBinary(model.cameras));
    WriteBytesAtomically(dir / "images.bin", ImagesBinary(model.images));
    WriteBytesAtomically(dir / "points3D.bin", PointsBinary(model.points3D));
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
