#include "mapping/map_bundle.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <set>

#include <fmt/format.h>

#include "core/depth_io.h"
#include "core/error.h"
#include "mapping/floor_plane.h"
#include "mapping/internal/bundle_bytes.h"

namespace dnd {
namespace {

// Every binary store starts with a magic, the bundle version and the payload size,
// and ends with a 64-bit FNV-1a hash of the payload, so that a truncated or
// bit-flipped file is reported as damaged instead of being read as garbage.
constexpr char kMagicPoints[8] = {'D', 'N', 'D', 'P', 'T', 'S', '0', '1'};
constexpr char kMagicImages[8] = {'D', 'N', 'D', 'I', 'M', 'G', '0', '1'};
constexpr char kMagicDense[8] = {'D', 'N', 'D', 'D', 'N', 'S', '0', '1'};
constexpr char kMagicDenseBlocks[8] = {'D', 'N', 'D', 'B', 'L', 'K', '0', '1'};
constexpr char kMagicRetrieval[8] = {'D', 'N', 'D', 'R', 'E', 'T', '0', '1'};

// An integer of the manifest, `j[key]`, within [lo, hi]; `file` names it in the error
// ("": the caller adds the context). A float (a count of 1e39, or
// 2.2e39 written out in digits) is refused, not converted: out of range that
// conversion is undefined behaviour (found by fuzz/ map_bundle, issue 23).
int64_t ManifestInteger(const nlohmann::json& j, const char* key, int64_t lo, int64_t hi, const std::string& file) {
  const nlohmann::json& v = j.at(key);
  bool ok = v.is_number_integer();
  int64_t value = 0;
  if (ok && v.is_number_unsigned()) {
    const uint64_t u = v.get<uint64_t>();
    ok = u <= static_cast<uint64_t>(hi);
    if (ok) value = static_cast<int64_t>(u);
  } else if (ok) {
    value = v.get<int64_t>();
  }
  if (!ok || value < lo || value > hi) {
    const std::string why =
        fmt::format("\"{}\" is {}, not an integer in [{}, {}]", key, v.dump().substr(0, 64), lo, hi);
    if (file.empty()) throw InputError(why);  // the caller names the file
    throw InputError(file, 0, "damaged manifest: " + why);
  }
  return value;
}

// Keys the manifest owns; everything else in it round-trips through MapBundle::info.
const std::set<std::string> kManifestKeys = {"format",       "version",      "points",      "images",
                                             "cameras",      "dense_points", "dense_blocks", "retrieval",
                                             kFloorPlaneKey, kCeilingPlaneKey};

// The manifest dnd writes nests 4 deep; 64 leaves room for any options a caller adds.
// Deeper documents are refused while parsing: nlohmann parses iteratively but copies
// recursively, and 10^6 nested arrays overflowed the stack (issue 23).
constexpr int kMaxManifestDepth = 64;
// Largest camera (pixels) a manifest may declare: the depth stage allocates images of
// this size, and 2147483647^2 threw std::bad_alloc naming nothing. 2^27 = 134 Mpx is
// beyond today's largest sensors.
constexpr int64_t kMaxCameraPixels = int64_t{1} << 27;

// Stored coordinates are float: inf and NaN get through memcpy, and crash the
// visibility and FLANN searches later, so each is checked where it is read.
bool AllFinite(const float* v, int n) {
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(v[i])) return false;
  return true;
}

uint64_t Fnv1a(const std::string& bytes) {
  uint64_t hash = 1469598103934665603ull;
  for (unsigned char c : bytes) {
    hash ^= c;
    hash *= 1099511628211ull;
  }
  return hash;
}

using internal::BundleReader;
using internal::BundleWriter;

void WriteStore(const fs::path& path, const char (&magic)[8], const std::string& payload) {
  BundleWriter header;
  header.PutBytes(magic, 8);
  header.Put<uint32_t>(static_cast<uint32_t>(kMapBundleVersion));
  header.Put<uint64_t>(payload.size());
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw InputError(path.string(), 0, "cannot write map bundle file");
  out.write(header.bytes().data(), static_cast<std::streamsize>(header.bytes().size()));
  out.write(payload.data(), static_cast<std::streamsize>(payload.size()));
  const uint64_t hash = Fnv1a(payload);
  out.write(reinterpret_cast<const char*>(&hash), sizeof(hash));
  if (!out) throw InputError(path.string(), 0, "write failed (disk full?)");
}

// Returns the verified payload of a store.
std::string ReadStore(const fs::path& path, const char (&magic)[8]) {
  if (!fs::is_regular_file(path)) throw InputError(path.string(), 0, "map bundle file is missing");
  const std::string bytes = ReadTextFile(path);
  constexpr size_t kHeader = 8 + 4 + 8;
  if (bytes.size() < kHeader + 8) throw InputError(path.string(), 0, "damaged map bundle file: truncated");
  if (std::memcmp(bytes.data(), magic, 8) != 0)
    throw InputError(path.string(), 0, "damaged map bundle file: wrong magic (not a dnd map store)");
  uint32_t version;
  uint64_t size;
  std::memcpy(&version, bytes.data() + 8, 4);
  std::memcpy(&size, bytes.data() + 12, 8);
  if (version != static_cast<uint32_t>(kMapBundleVersion))
    throw InputError(path.string(), 0,
                     fmt::format("map bundle store version {} is not supported (this build reads "
                                 "version {}); rebuild the map with dnd map",
                                 version, kMapBundleVersion));
  if (size != bytes.size() - kHeader - 8)
    throw InputError(path.string(), 0, "damaged map bundle file: truncated or padded");
  std::string payload = bytes.substr(kHeader, size);
  uint64_t hash;
  std::memcpy(&hash, bytes.data() + kHeader + size, 8);
  if (hash != Fnv1a(payload)) throw InputError(path.string(), 0, "damaged map bundle file: checksum mismatch");
  return payload;
}

void WritePly(const fs::path& path, const std::vector<MapPoint>& points) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw InputError(path.string(), 0, "cannot write point cloud");
  out << "ply\nformat binary_little_endian 1.0\ncomment dnd map points\n"
      << "element vertex " << points.size() << "\n"
      << "property float x\nproperty float y\nproperty float z\n"
      << "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n";
  for (const MapPoint& p : points) {
    out.write(reinterpret_cast<const char*>(p.point_in_world.data()), 3 * sizeof(float));
    out.write(reinterpret_cast<const char*>(p.color.data()), 3);
  }
  if (!out) throw InputError(path.string(), 0, "write failed (disk full?)");
}

std::string EncodePoints(const std::vector<MapPoint>& points) {
  BundleWriter w;
  w.Put<uint64_t>(points.size());
  for (const MapPoint& p : points) {
    w.PutBytes(p.point_in_world.data(), 3 * sizeof(float));
    w.PutBytes(p.color.data(), 3);
    w.Put<float>(p.error);
    w.Put<uint32_t>(p.track_length);
  }
  return w.bytes();
}

std::vector<MapPoint> DecodePoints(const std::string& payload, const std::string& file) {
  BundleReader r(payload, file);
  const uint64_t n = r.Get<uint64_t>();
  if (n > payload.size() / 23) r.Fail("point count larger than the file");
  std::vector<MapPoint> points(n);
  for (size_t i = 0; i < points.size(); ++i) {
    MapPoint& p = points[i];
    r.GetBytes(p.point_in_world.data(), 3 * sizeof(float));
    r.GetBytes(p.color.data(), 3);
    p.error = r.Get<float>();
    p.track_length = r.Get<uint32_t>();
    if (!AllFinite(p.point_in_world.data(), 3) || !std::isfinite(p.error))
      r.Fail(fmt::format("point {} has a non-finite coordinate or error", i));
  }
  if (!r.AtEnd()) r.Fail("trailing bytes");
  return points;
}

std::string EncodeImages(const std::vector<MapImage>& images) {
  BundleWriter w;
  w.Put<uint64_t>(images.size());
  for (const MapImage& im : images) {
    w.PutString(im.name);
    w.PutString(im.camera_id);
    const Eigen::Quaterniond& q = im.cam_from_world.rotation;
    const Eigen::Vector3d& t = im.cam_from_world.translation;
    for (double v : {q.w(), q.x(), q.y(), q.z(), t.x(), t.y(), t.z()}) w.Put<double>(v);
    const uint64_t n = im.keypoints.size();
    if (im.point_ids.size() != n)
      throw InternalError(fmt::format("map image {}: {} keypoints but {} point ids", im.name, n,
                                      im.point_ids.size()));
    if (n > 0 && (im.descriptors.rows != static_cast<int>(n) || im.descriptors.cols != 128 ||
                  im.descriptors.type() != CV_8U))
      throw InternalError(fmt::format("map image {}: descriptors must be {} x 128 CV_8U", im.name, n));
    w.Put<uint64_t>(n);
    for (const cv::KeyPoint& kp : im.keypoints) {
      w.Put<float>(kp.pt.x);
      w.Put<float>(kp.pt.y);
      w.Put<float>(kp.size);
      w.Put<float>(kp.angle);
      w.Put<float>(kp.response);
      w.Put<int32_t>(kp.octave);
    }
    for (uint64_t i = 0; i < n; ++i) w.PutBytes(im.descriptors.ptr<uint8_t>(static_cast<int>(i)), 128);
    w.PutBytes(im.point_ids.data(), n * sizeof(int32_t));
  }
  return w.bytes();
}

std::vector<MapImage> DecodeImages(const std::string& payload, const std::string& file,
                                   size_t num_points) {
  BundleReader r(payload, file);
  const uint64_t count = r.Get<uint64_t>();
  if (count > payload.size() / 64) r.Fail("image count larger than the file");
  std::vector<MapImage> images(count);
  for (MapImage& im : images) {
    im.name = r.GetString();
    im.camera_id = r.GetString();
    double v[7];
    for (double& x : v) x = r.Get<double>();
    const double qnorm = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + v[3] * v[3]);
    if (!std::isfinite(qnorm) || qnorm < 1e-12 || !std::isfinite(v[4]) || !std::isfinite(v[5]) ||
        !std::isfinite(v[6]))
      r.Fail(fmt::format("image {} has a non-finite pose or a zero quaternion", im.name.substr(0, 200)));
    im.cam_from_world = Rigid3d(Eigen::Quaterniond(v[0], v[1], v[2], v[3]), Eigen::Vector3d(v[4], v[5], v[6]));
    const uint64_t n = r.Get<uint64_t>();
    if (n > payload.size() / (24 + 128 + 4)) r.Fail("keypoint count larger than the file");
    im.keypoints.resize(n);
    for (cv::KeyPoint& kp : im.keypoints) {
      kp.pt.x = r.Get<float>();
      kp.pt.y = r.Get<float>();
      kp.size = r.Get<float>();
      kp.angle = r.Get<float>();
      kp.response = r.Get<float>();
      kp.octave = r.Get<int32_t>();
    }
    im.descriptors.create(static_cast<int>(n), 128, CV_8U);
    if (n > 0) r.GetBytes(im.descriptors.data, n * 128);
    im.point_ids.resize(n);
    r.GetBytes(im.point_ids.data(), n * sizeof(int32_t));
    for (int32_t id : im.point_ids)
      if (id < -1 || id >= static_cast<int64_t>(num_points))
        r.Fail(fmt::format("image {} refers to point {} of {}", im.name, id, num_points));
  }
  if (!r.AtEnd()) r.Fail("trailing bytes");
  return images;
}

std::string EncodeDense(const std::vector<DensePoint>& dense, size_t num_images) {
  BundleWriter w;
  w.Put<uint64_t>(dense.size());
  for (const DensePoint& p : dense) {
    w.PutBytes(p.point_in_world.data(), 3 * sizeof(float));
    w.PutBytes(p.normal.data(), 3 * sizeof(float));
    w.PutBytes(p.color.data(), 3);
    for (uint32_t view : p.views)
      if (view >= num_images)
        throw InternalError(fmt::format("dense point observed by image {} of {}", view, num_images));
    w.Put<uint32_t>(static_cast<uint32_t>(p.views.size()));
    if (!p.views.empty()) w.PutBytes(p.views.data(), p.views.size() * sizeof(uint32_t));
  }
  return w.bytes();
}

std::vector<DensePoint> DecodeDense(const std::string& payload, const std::string& file, size_t num_images) {
  BundleReader r(payload, file);
  const uint64_t n = r.Get<uint64_t>();
  if (n > payload.size() / 31) r.Fail("dense point count larger than the file");
  std::vector<DensePoint> dense(n);
  for (DensePoint& p : dense) {
    r.GetBytes(p.point_in_world.data(), 3 * sizeof(float));
    r.GetBytes(p.normal.data(), 3 * sizeof(float));
    r.GetBytes(p.color.data(), 3);
    if (!AllFinite(p.point_in_world.data(), 3) || !AllFinite(p.normal.data(), 3))
      r.Fail(fmt::format("dense point {} has a non-finite coordinate or normal", &p - dense.data()));
    const uint32_t num_views = r.Get<uint32_t>();
    if (num_views > num_images) r.Fail(fmt::format("dense point observed by {} of {} images", num_views, num_images));
    p.views.resize(num_views);
    if (num_views > 0) r.GetBytes(p.views.data(), num_views * sizeof(uint32_t));
    for (uint32_t view : p.views)
      if (view >= num_images) r.Fail(fmt::format("dense point observed by image {} of {}", view, num_images));
  }
  if (!r.AtEnd()) r.Fail("trailing bytes");
  return dense;
}

nlohmann::json CamerasToJson(const std::map<std::string, Camera>& cameras) {
  nlohmann::json out = nlohmann::json::object();
  for (const auto& [id, cam] : cameras)
    out[id] = {{"model", CameraModelToString(cam.model)},
               {"width", cam.width},
               {"height", cam.height},
               {"params", cam.params}};
  return out;
}

std::map<std::string, Camera> CamerasFromJson(const nlohmann::json& j, const std::string& file) {
  std::map<std::string, Camera> cameras;
  if (!j.is_object()) throw InputError(file, 0, "damaged manifest: \"cameras\" is not an object");
  for (const auto& [id, c] : j.items()) {
    try {
      const int width = static_cast<int>(ManifestInteger(c, "width", INT32_MIN, INT32_MAX, ""));
      const int height = static_cast<int>(ManifestInteger(c, "height", INT32_MIN, INT32_MAX, ""));
      if (width > 0 && height > 0 && int64_t{width} * height > kMaxCameraPixels)
        throw InputError(fmt::format("{}x{} pixels is larger than the {} dnd accepts", width, height,
                                     kMaxCameraPixels));
      Camera cam = Camera::FromModel(c.at("model").get<std::string>(), width, height,
                                     c.at("params").get<std::vector<double>>());
      cameras[id] = cam;
    } catch (const nlohmann::json::exception& e) {
      throw InputError(file, 0, "damaged manifest: camera " + id.substr(0, 200) + ": " + e.what());
    } catch (const InputError& e) {
      // Camera's own checks name the camera, not the file.
      throw InputError(file, 0, "damaged manifest: camera " + id.substr(0, 200) + ": " + e.what());
    }
  }
  return cameras;
}

}  // namespace

void MapBundle::Save(const fs::path& dir) const {
  for (const MapImage& im : images)
    if (!cameras.count(im.camera_id))
      throw InternalError("map image " + im.name + " uses unknown camera " + im.camera_id);
  StagingDir staging(dir);
  const fs::path root = staging.path();

  nlohmann::json manifest = info.is_object() ? info : nlohmann::json::object();
  for (const std::string& key : kManifestKeys) manifest.erase(key);
  manifest["format"] = "dnd-map";
  manifest["version"] = kMapBundleVersion;
  manifest["points"] = points.size();
  manifest["images"] = images.size();
  manifest["dense_points"] = dense.size();
  manifest["retrieval"] = !retrieval_blob.empty();
  manifest["cameras"] = CamerasToJson(cameras);
  if (floor_in_world) manifest[kFloorPlaneKey] = PlaneToJson(*floor_in_world);
  if (ceiling_in_world) manifest[kCeilingPlaneKey] = PlaneToJson(*ceiling_in_world);

  WritePly(root / "points.ply", points);
  WriteStore(root / "points.bin", kMagicPoints, EncodePoints(points));
  WriteStore(root / "images.bin", kMagicImages, EncodeImages(images));
  if (!dense.empty()) WriteStore(root / "dense.bin", kMagicDense, EncodeDense(dense, images.size()));
  // An index that no longer fits the cloud (changed after it was built) is left
  // out: Load builds a fresh one.
  if (!dense.empty() && dense_blocks && dense_blocks->in_cloud_order() &&
      dense_blocks->num_points() == static_cast<int>(dense.size()) &&
      dense_blocks->content_key() == DenseBlockIndex::ContentKey(dense)) {
    WriteStore(root / "dense_blocks.bin", kMagicDenseBlocks, dense_blocks->Encode());
    manifest["dense_blocks"] = {{"blocks", dense_blocks->blocks().size()},
                                {"block_size_m", dense_blocks->options().block_size},
                                {"levels", dense_blocks->options().levels}};
  }
  if (!retrieval_blob.empty())
    WriteStore(root / "retrieval.bin", kMagicRetrieval,
               std::string(retrieval_blob.begin(), retrieval_blob.end()));
  for (const auto& [name, mask] : mover_masks) {
    // Image names come from the mapping kapture: keep them inside the bundle.
    const fs::path relative = fs::path(name).lexically_normal();
    if (relative.empty() || relative.is_absolute() || *relative.begin() == "..")
      throw InputError("map bundle: image name '" + name + "' leaves the bundle folder");
    const fs::path path = root / "masks" / (relative.string() + ".png");
    fs::create_directories(path.parent_path());
    WriteMask16(path.string(), mask);
  }
  // The manifest goes last: a staging dir without one is recognisably incomplete.
  WriteTextFile(root / "manifest.json", manifest.dump(2) + "\n");
  staging.Commit();
}

MapBundle MapBundle::Load(const fs::path& dir) {
  if (!fs::is_directory(dir)) throw InputError(dir.string(), 0, "map bundle folder does not exist");
  const fs::path manifest_path = dir / "manifest.json";
  const std::string mfile = manifest_path.string();
  if (!fs::is_regular_file(manifest_path))
    throw InputError(mfile, 0, "not a map bundle (manifest.json is missing)");
  nlohmann::json manifest;
  try {
    const nlohmann::json::parser_callback_t cap_depth = [&](int depth, nlohmann::json::parse_event_t event,
                                                            nlohmann::json&) {
      if ((event == nlohmann::json::parse_event_t::object_start ||
           event == nlohmann::json::parse_event_t::array_start) &&
          depth >= kMaxManifestDepth)
        throw InputError(mfile, 0, fmt::format("damaged manifest: nested deeper than {} levels", kMaxManifestDepth));
      return true;
    };
    manifest = nlohmann::json::parse(ReadTextFile(manifest_path), cap_depth);
  } catch (const nlohmann::json::exception& e) {
    throw InputError(mfile, 0, std::string("damaged manifest (invalid JSON): ") + e.what());
  }
  MapBundle map;
  size_t num_points = 0, num_images = 0, num_dense = 0;
  bool has_retrieval = false, has_dense_blocks = false;
  try {
    if (!manifest.is_object() || manifest.value("format", "") != "dnd-map")
      throw InputError(mfile, 0, "not a dnd map bundle (\"format\" is not \"dnd-map\")");
    const int version = static_cast<int>(ManifestInteger(manifest, "version", INT32_MIN, INT32_MAX, mfile));
    if (version != kMapBundleVersion)
      throw InputError(mfile, 0,
                       fmt::format("map bundle format version {} is not supported (this build reads "
                                   "version {}); rebuild the map with dnd map",
                                   version, kMapBundleVersion));
    num_points = ManifestInteger(manifest, "points", 0, INT64_MAX, mfile);
    num_images = ManifestInteger(manifest, "images", 0, INT64_MAX, mfile);
    num_dense = manifest.contains("dense_points") ? ManifestInteger(manifest, "dense_points", 0, INT64_MAX, mfile) : 0;
    has_retrieval = manifest.value("retrieval", false);
    has_dense_blocks = manifest.contains("dense_blocks");
    map.cameras = CamerasFromJson(manifest.at("cameras"), mfile);
  } catch (const nlohmann::json::exception& e) {
    throw InputError(mfile, 0, std::string("damaged manifest: ") + e.what());
  }

  const fs::path points_path = dir / "points.bin";
  map.points = DecodePoints(ReadStore(points_path, kMagicPoints), points_path.string());
  if (map.points.size() != num_points)
    throw InputError(points_path.string(), 0,
                     fmt::format("damaged map bundle: {} points, manifest says {}", map.points.size(), num_points));
  const fs::path images_path = dir / "images.bin";
  map.images = DecodeImages(ReadStore(images_path, kMagicImages), images_path.string(), map.points.size());
  if (map.images.size() != num_images)
    throw InputError(images_path.string(), 0,
                     fmt::format("damaged map bundle: {} images, manifest says {}", map.images.size(), num_images));
  for (const MapImage& im : map.images)
    if (!map.cameras.count(im.camera_id))
      throw InputError(images_path.string(), 0, "image " + im.name + " uses camera " + im.camera_id +
                                                    " that the manifest does not list");
  if (num_dense > 0) {
    const fs::path dense_path = dir / "dense.bin";
    map.dense = DecodeDense(ReadStore(dense_path, kMagicDense), dense_path.string(), map.images.size());
    if (map.dense.size() != num_dense)
      throw InputError(dense_path.string(), 0, "damaged map bundle: dense point count differs from the manifest");
    const fs::path blocks_path = dir / "dense_blocks.bin";
    if (has_dense_blocks)
      map.dense_blocks = std::make_shared<const DenseBlockIndex>(DenseBlockIndex::Decode(
          ReadStore(blocks_path, kMagicDenseBlocks), map.dense, blocks_path.string()));
    else  // a bundle from before the index (its points in their fusion order)
      try {
        map.dense_blocks = std::make_shared<const DenseBlockIndex>(DenseBlockIndex::Build(map.dense));
      } catch (const InputError& e) {
        throw InputError(dense_path.string(), 0, std::string("damaged map bundle: ") + e.what());
      }
  }
  if (has_retrieval) {
    const std::string blob = ReadStore(dir / "retrieval.bin", kMagicRetrieval);
    map.retrieval_blob.assign(blob.begin(), blob.end());
  }
  try {
    map.floor_in_world = PlaneFromJson(manifest, kFloorPlaneKey);
    map.ceiling_in_world = PlaneFromJson(manifest, kCeilingPlaneKey);
  } catch (const InputError& e) {
    throw InputError((dir / "manifest.json").string(), 0, std::string("damaged manifest: ") + e.what());
  }
  map.info = nlohmann::json::object();
  for (const auto& [key, value] : manifest.items())
    if (!kManifestKeys.count(key)) map.info[key] = value;
  return map;
}

bool RecordedOctaves(const MapBundle& map, FeatureOptions* features) {
  if (!map.info.is_object() || !map.info.contains("options")) return false;
  const nlohmann::json& options = map.info["options"];
  if (!options.is_object() || !options.contains("features") || !options["features"].is_object()) return false;
  const nlohmann::json& recorded = options["features"];
  auto integer = [&](const char* key, int absent) {
    if (!recorded.contains(key)) return absent;
    const nlohmann::json& v = recorded[key];
    if (!v.is_number_integer()) {
      throw InputError("manifest.json", 0, std::string("map bundle: options.features.") + key + " " + v.dump() +
                                               " is not an integer");
    }
    return v.get<int>();
  };
  FeatureOptions recorded_options = *features;
  recorded_options.first_octave = integer("first_octave", -1);
  recorded_options.double_below_long_side = integer("double_below_long_side", 0);
  std::string why;
  if (!recorded_options.Check(&why)) throw InputError("manifest.json", 0, "map bundle: options." + why + " (recorded)");
  *features = recorded_options;
  return true;
}

nlohmann::json FeatureOptionsToJson(const FeatureOptions& features) {
  return {{"max_features", features.max_features},
          {"contrast_threshold", features.contrast_threshold},
          {"edge_threshold", features.edge_threshold},
          {"octave_layers", features.octave_layers},
          {"first_octave", features.first_octave},
          {"double_below_long_side", features.double_below_long_side},
          {"target_features", features.target_features},
          {"min_contrast_threshold", features.min_contrast_threshold},
          {"full_contrast_spread", features.full_contrast_spread},
          {"soft_target_features", features.soft_target_features}};
}

bool RecordedFeatureOptions(const MapBundle& map, FeatureOptions* features) {
  if (!map.info.is_object() || !map.info.contains("options")) return false;
  const nlohmann::json& options = map.info["options"];
  if (!options.is_object() || !options.contains("features") || !options["features"].is_object()) return false;
  const nlohmann::json& recorded = options["features"];
  auto number = [&](const char* key, double absent, bool integer) {
    if (!recorded.contains(key)) return absent;
    const nlohmann::json& v = recorded[key];
    if (integer ? !v.is_number_integer() : !v.is_number()) {
      throw InputError("manifest.json", 0, std::string("map bundle: options.features.") + key + " " + v.dump() +
                                               (integer ? " is not an integer" : " is not a number"));
    }
    return v.get<double>();
  };
  // Integer options are range-checked before they become ints: a double such as 1e18
  // cast to int is undefined behaviour.
  auto count = [&](const char* key, int absent) {
    const double v = number(key, absent, true);
    if (!(v >= 0 && v <= 1e7))
      throw InputError("manifest.json", 0,
                       std::string("map bundle: options.features.") + key + " " + recorded[key].dump() +
                           " is outside [0, 10000000]");
    return static_cast<int>(v);
  };
  FeatureOptions recorded_options = *features;
  recorded_options.contrast_threshold = number("contrast_threshold", features->contrast_threshold, false);
  recorded_options.edge_threshold = number("edge_threshold", features->edge_threshold, false);
  recorded_options.octave_layers = count("octave_layers", features->octave_layers);
  recorded_options.target_features = count("target_features", 0);
  recorded_options.min_contrast_threshold =
      number("min_contrast_threshold", features->min_contrast_threshold, false);
  // Bundles from before the option were detected with absolute thresholds.
  recorded_options.full_contrast_spread = number("full_contrast_spread", 0.0, false);
  recorded_options.soft_target_features = count("soft_target_features", 0);
  std::string why;
  if (!recorded_options.Check(&why)) throw InputError("manifest.json", 0, "map bundle: options." + why + " (recorded)");
  *features = recorded_options;
  return true;
}

}  // namespace dnd
