// COLMAP model files in the binary layout (datasets/colmap_model.cc describes it).
#include <cstring>
#include <fstream>

#include <fmt/format.h>

#include "core/error.h"
#include "datasets/internal/colmap_files.h"
#include "datasets/internal/text_parse.h"

namespace dnd::internal {
namespace {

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

}  // namespace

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

}  // namespace dnd::internal
