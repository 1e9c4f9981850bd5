// kapture 1.1 text files (https://github.com/naver/kapture, kapture_format.adoc).
// Camera intrinsics in sensors.txt use COLMAP's model names and parameter order
// with dnd's pixel convention (top-left pixel centre at (0,0)); only COLMAP files
// carry the +0.5 offset (datasets/colmap_model.h).
#include "datasets/kapture.h"

#include <algorithm>
#include <set>
#include <sstream>

#include <fmt/format.h>

#include "core/depth_io.h"
#include "core/error.h"
#include "datasets/internal/text_parse.h"

namespace dnd {
namespace {

using internal::DataLines;
using internal::FormatDouble;
using internal::ParseDouble;
using internal::ParseInt64;
using internal::SplitComma;

constexpr const char* kHeader = "# kapture format: 1.1\n";

fs::path SensorsDir(const fs::path& root) { return root / "sensors"; }

void ExpectFields(const std::vector<std::string>& fields, size_t n, const std::string& what,
                  const std::string& file, int line) {
  if (fields.size() != n) {
    throw InputError(file, line,
                     fmt::format("expected {} comma-separated fields ({}), found {}", n, what,
                                 fields.size()));
  }
}

Rigid3d ParsePose(const std::vector<std::string>& f, size_t first, const std::string& file,
                  int line) {
  double v[7];
  static const char* names[7] = {"qw", "qx", "qy", "qz", "tx", "ty", "tz"};
  for (int i = 0; i < 7; ++i) v[i] = ParseDouble(f[first + i], names[i], file, line);
  internal::CheckPose(v, file, line);
  return CamFromWorldFromKapture(v[0], v[1], v[2], v[3], v[4], v[5], v[6]);
}

std::string FormatPose(const Rigid3d& pose) {
  const Eigen::Quaterniond& q = pose.rotation;
  const Eigen::Vector3d& t = pose.translation;
  return fmt::format("{}, {}, {}, {}, {}, {}, {}", FormatDouble(q.w()), FormatDouble(q.x()),
                     FormatDouble(q.y()), FormatDouble(q.z()), FormatDouble(t.x()),
                     FormatDouble(t.y()), FormatDouble(t.z()));
}

void ReadSensors(const fs::path& path, Kapture* kapture) {
  const std::string file = path.string();
  for (const auto& line : DataLines(ReadTextFile(path))) {
    const auto f = SplitComma(line.text);
    if (f.size() < 3) {
      throw InputError(file, line.number,
                       "expected 'sensor_id, name, sensor_type, [model, width, height, params...]'");
    }
    KaptureSensor sensor;
    sensor.id = f[0];
    sensor.name = f[1];
    sensor.type = f[2];
    if (sensor.id.empty()) throw InputError(file, line.number, "empty sensor id");
    if (sensor.type != "camera" && sensor.type != "depth") {
      throw InputError(file, line.number,
                       fmt::format("unsupported sensor type '{}' (dnd reads camera and depth)",
                                   sensor.type));
    }
    if (f.size() < 6) {
      throw InputError(file, line.number,
                       fmt::format("sensor '{}' needs 'model, width, height, params...'", sensor.id));
    }
    const int64_t width = ParseInt64(f[4], "width", file, line.number);
    const int64_t height = ParseInt64(f[5], "height", file, line.number);
    std::vector<double> params;
    for (size_t i = 6; i < f.size(); ++i) {
      params.push_back(ParseDouble(f[i], fmt::format("parameter {}", i - 5), file, line.number));
    }
    try {
      if (width <= 0 || height <= 0 || width > 1 << 20 || height > 1 << 20) {
        throw InputError(fmt::format("invalid image size {}x{}", width, height));
      }
      sensor.camera = Camera::FromModel(f[3], static_cast<int>(width), static_cast<int>(height),
                                        params);
    } catch (const InputError& e) {
      throw InputError(file, line.number, fmt::format("sensor '{}': {}", sensor.id, e.what()));
    }
    if (!kapture->sensors.emplace(sensor.id, sensor).second) {
      throw InputError(file, line.number, fmt::format("duplicate sensor id '{}'", sensor.id));
    }
  }
}

void ReadRigs(const fs::path& path, Kapture* kapture) {
  const std::string file = path.string();
  for (const auto& line : DataLines(ReadTextFile(path))) {
    const auto f = SplitComma(line.text);
    ExpectFields(f, 9, "rig_id, sensor_id, qw, qx, qy, qz, tx, ty, tz", file, line.number);
    KaptureRigSensor rig;
    rig.rig_id = f[0];
    rig.sensor_id = f[1];
    if (rig.rig_id.empty() || rig.sensor_id.empty()) {
      throw InputError(file, line.number, "empty rig or sensor id");
    }
    if (!kapture->sensors.count(rig.sensor_id)) {
      throw InputError(file, line.number, fmt::format("unknown sensor '{}'", rig.sensor_id));
    }
    rig.sensor_from_rig = ParsePose(f, 2, file, line.number);
    kapture->rigs.push_back(rig);
  }
}

bool IsDevice(const Kapture& kapture, const std::string& id) {
  if (kapture.sensors.count(id)) return true;
  return std::any_of(kapture.rigs.begin(), kapture.rigs.end(),
                     [&](const KaptureRigSensor& r) { return r.rig_id == id; });
}

// Devices are checked against `kapture` when it is given (a kapture folder's own
// trajectories.txt), not for a stand-alone file (dnd depth --poses).
KaptureTrajectories ReadTrajectories(const fs::path& path, const Kapture* kapture) {
  const std::string file = path.string();
  KaptureTrajectories trajectories;
  for (const auto& line : DataLines(ReadTextFile(path))) {
    const auto f = SplitComma(line.text);
    ExpectFields(f, 9, "timestamp, device_id, qw, qx, qy, qz, tx, ty, tz", file, line.number);
    const int64_t timestamp = ParseInt64(f[0], "timestamp", file, line.number);
    if (f[1].empty()) throw InputError(file, line.number, "empty device id");
    if (kapture && !IsDevice(*kapture, f[1])) {
      throw InputError(file, line.number, fmt::format("unknown device '{}'", f[1]));
    }
    const Rigid3d pose = ParsePose(f, 2, file, line.number);
    if (!trajectories.emplace(std::make_pair(timestamp, f[1]), pose).second) {
      throw InputError(file, line.number,
                       fmt::format("duplicate pose for ({}, {})", timestamp, f[1]));
    }
  }
  return trajectories;
}

void ReadRecords(const fs::path& path, const std::string& expected_type, Kapture* kapture,
                 std::vector<KaptureRecord>* records) {
  const std::string file = path.string();
  for (const auto& line : DataLines(ReadTextFile(path))) {
    const auto f = SplitComma(line.text);
    ExpectFields(f, 3, "timestamp, device_id, path", file, line.number);
    KaptureRecord record;
    record.timestamp = ParseInt64(f[0], "timestamp", file, line.number);
    record.sensor_id = f[1];
    record.path = f[2];
    auto it = kapture->sensors.find(record.sensor_id);
    if (it == kapture->sensors.end()) {
      throw InputError(file, line.number, fmt::format("unknown sensor '{}'", record.sensor_id));
    }
    if (it->second.type != expected_type) {
      throw InputError(file, line.number,
                       fmt::format("sensor '{}' is of type '{}', expected '{}'", record.sensor_id,
                                   it->second.type, expected_type));
    }
    internal::CheckPathInsideRoot(record.path, "record path (relative to records_data)", file,
                                  line.number);
    records->push_back(record);
  }
}

void WriteOrRemove(const fs::path& path, const std::string& comment, const std::string& body,
                   bool present) {
  if (!present) {
    std::error_code ec;
    fs::remove(path, ec);
    return;
  }
  WriteTextFile(path, std::string(kHeader) + comment + body);
}

std::string FormatRecords(const std::vector<KaptureRecord>& records) {
  std::string out;
  for (const auto& r : records) out += fmt::format("{}, {}, {}\n", r.timestamp, r.sensor_id, r.path);
  return out;
}

}  // namespace

std::optional<Rigid3d> Kapture::CamFromWorld(const KaptureRecord& record) const {
  auto it = trajectories.find({record.timestamp, record.sensor_id});
  if (it != trajectories.end()) return it->second;
  for (const auto& rig : rigs) {
    if (rig.sensor_id != record.sensor_id) continue;
    auto rig_it = trajectories.find({record.timestamp, rig.rig_id});
    if (rig_it != trajectories.end()) return rig.sensor_from_rig * rig_it->second;
  }
  return std::nullopt;
}

const KaptureRecord* Kapture::DepthRecordForImagePath(const std::string& image_path) const {
  for (const KaptureRecord& r : records_camera)
    if (r.path == image_path) return DepthRecordFor(r);
  return nullptr;
}

const KaptureRecord* Kapture::DepthRecordFor(const KaptureRecord& image_record) const {
  std::string depth_id = image_record.sensor_id + "_depth";
  if (!sensors.count(depth_id)) {
    // Fall back to the only depth sensor, if there is exactly one.
    std::string only;
    int n = 0;
    for (const auto& [id, sensor] : sensors) {
      if (sensor.type == "depth") {
        only = id;
        ++n;
      }
    }
    if (n != 1) return nullptr;
    depth_id = only;
  }
  for (const auto& record : records_depth) {
    if (record.timestamp == image_record.timestamp && record.sensor_id == depth_id) return &record;
  }
  return nullptr;
}

const KaptureSensor& Kapture::Sensor(const std::string& id) const {
  auto it = sensors.find(id);
  if (it == sensors.end()) throw InputError(fmt::format("unknown kapture sensor '{}'", id));
  return it->second;
}

Kapture ReadKapture(const fs::path& root) {
  if (!fs::is_directory(root)) {
    throw InputError(root.string(), 0, "kapture folder not found");
  }
  const fs::path sensors_txt = SensorsDir(root) / "sensors.txt";
  if (!fs::is_regular_file(sensors_txt)) {
    throw InputError(sensors_txt.string(), 0, "missing (not a kapture folder?)");
  }
  Kapture kapture;
  ReadSensors(sensors_txt, &kapture);
  const fs::path rigs_txt = SensorsDir(root) / "rigs.txt";
  if (fs::exists(rigs_txt)) ReadRigs(rigs_txt, &kapture);
  const fs::path trajectories_txt = SensorsDir(root) / "trajectories.txt";
  if (fs::exists(trajectories_txt)) kapture.trajectories = ReadTrajectories(trajectories_txt, &kapture);
  const fs::path camera_txt = SensorsDir(root) / "records_camera.txt";
  if (fs::exists(camera_txt)) ReadRecords(camera_txt, "camera", &kapture, &kapture.records_camera);
  const fs::path depth_txt = SensorsDir(root) / "records_depth.txt";
  if (fs::exists(depth_txt)) ReadRecords(depth_txt, "depth", &kapture, &kapture.records_depth);
  return kapture;
}

void WriteKapture(const fs::path& root, const Kapture& kapture) {
  const fs::path dir = SensorsDir(root);
  fs::create_directories(dir);

  std::string sensors;
  for (const auto& [id, sensor] : kapture.sensors) {
    if (id != sensor.id) throw InternalError(fmt::format("sensor key '{}' != id '{}'", id, sensor.id));
    const Camera& c = sensor.camera;
    std::string line = fmt::format("{}, {}, {}, {}, {}, {}", sensor.id, sensor.name, sensor.type,
                                   CameraModelToString(c.model), c.width, c.height);
    for (double p : c.params) line += ", " + FormatDouble(p);
    sensors += line + "\n";
  }
  WriteTextFile(dir / "sensors.txt",
                std::string(kHeader) + "# sensor_id, name, sensor_type, [sensor_params]+\n" + sensors);

  std::string rigs;
  for (const auto& r : kapture.rigs) {
    rigs += fmt::format("{}, {}, {}\n", r.rig_id, r.sensor_id, FormatPose(r.sensor_from_rig));
  }
  WriteOrRemove(dir / "rigs.txt", "# rig_id, sensor_id, qw, qx, qy, qz, tx, ty, tz\n", rigs,
                !kapture.rigs.empty());

  if (kapture.trajectories.empty()) {
    WriteOrRemove(dir / "trajectories.txt", "", "", false);
  } else {
    WriteKaptureTrajectories(dir / "trajectories.txt", kapture.trajectories);
  }
  WriteOrRemove(dir / "records_camera.txt", "# timestamp, device_id, image_path\n",
                FormatRecords(kapture.records_camera), !kapture.records_camera.empty());
  WriteOrRemove(dir / "records_depth.txt", "# timestamp, device_id, depth_map_path\n",
                FormatRecords(kapture.records_depth), !kapture.records_depth.empty());
}

void WriteKaptureTrajectories(const fs::path& path, const KaptureTrajectories& trajectories, PoseDigits digits) {
  std::string text = std::string(kHeader) + "# timestamp, device_id, qw, qx, qy, qz, tx, ty, tz\n";
  for (const auto& [key, pose] : trajectories) {
    const Eigen::Quaterniond& q = pose.rotation;
    const Eigen::Vector3d& t = pose.translation;
    if (digits == PoseDigits::kShortest) {
      text += fmt::format("{}, {}, {}\n", key.first, key.second, FormatPose(pose));
    } else {
      text += fmt::format("{}, {}, {:.17g}, {:.17g}, {:.17g}, {:.17g}, {:.17g}, {:.17g}, {:.17g}\n", key.first,
                          key.second, q.w(), q.x(), q.y(), q.z(), t.x(), t.y(), t.z());
    }
  }
  WriteTextFile(path, text);
}

KaptureTrajectories ReadKaptureTrajectories(const fs::path& path) {
  if (!fs::is_regular_file(path)) throw InputError(path.string(), 0, "trajectories file not found");
  return ReadTrajectories(path, nullptr);
}

fs::path RecordsDataDir(const fs::path& root) { return root / "sensors" / "records_data"; }

fs::path RecordPath(const fs::path& root, const KaptureRecord& record) {
  return RecordsDataDir(root) / record.path;
}

fs::path MaskPath(const fs::path& root, const std::string& image_path) {
  return root / "masks" / (image_path + ".png");
}

cv::Mat ReadMaskIfPresent(const fs::path& root, const std::string& image_path) {
  const fs::path path = MaskPath(root, image_path);
  return fs::exists(path) ? ReadMask16(path.string()) : cv::Mat();
}

std::string DepthPathForImage(const std::string& image_path) {
  return fs::path(image_path).replace_extension(".depth").generic_string();
}

}  // namespace dnd
