#include "datasets/tum_import.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <optional>
#include <set>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <tbb/parallel_for.h>

#include "core/camera.h"
#include "core/depth_io.h"
#include "core/error.h"
#include "core/progress.h"
#include "core/rigid3.h"
#include "datasets/internal/text_parse.h"
#include "datasets/kapture.h"

namespace dnd {
namespace {

using internal::DataLines;
using internal::ParseDouble;
using internal::SplitSpace;

constexpr const char* kCameraId = "cam0";
constexpr const char* kDepthId = "cam0_depth";

struct Stamped {
  double t = 0;  // seconds
  std::string path;
};

struct Frame {
  double t_rgb = 0;
  std::string rgb;
  std::string depth;
  Rigid3d cam_from_world;
  // The camera at the depth frame's own instant, when the ground truth covers it.
  std::optional<Rigid3d> depth_cam_from_world;
};

int64_t Microseconds(double seconds) { return std::llround(seconds * 1e6); }

std::vector<Stamped> ReadStampedList(const fs::path& path) {
  if (!fs::is_regular_file(path)) throw InputError(path.string(), 0, "missing");
  const std::string file = path.string();
  std::vector<Stamped> list;
  for (const auto& line : DataLines(ReadTextFile(path))) {
    const auto f = SplitSpace(line.text);
    if (f.size() != 2) throw InputError(file, line.number, "expected 'timestamp path'");
    list.push_back({ParseDouble(f[0], "timestamp", file, line.number), f[1]});
  }
  std::sort(list.begin(), list.end(), [](const Stamped& a, const Stamped& b) { return a.t < b.t; });
  return list;
}

// TUM's associate.py: candidate pairs within max_difference, taken greedily by
// increasing time difference, each stamp used once.
std::vector<std::pair<Stamped, Stamped>> Associate(const std::vector<Stamped>& rgb,
                                                   const std::vector<Stamped>& depth,
                                                   double max_difference) {
  struct Candidate {
    double diff;
    size_t i, j;
  };
  std::vector<Candidate> candidates;
  size_t start = 0;
  for (size_t i = 0; i < rgb.size(); ++i) {
    while (start < depth.size() && depth[start].t < rgb[i].t - max_difference) ++start;
    for (size_t j = start; j < depth.size() && depth[j].t <= rgb[i].t + max_difference; ++j) {
      candidates.push_back({std::abs(rgb[i].t - depth[j].t), i, j});
    }
  }
  std::sort(candidates.begin(), candidates.end(), [](const Candidate& a, const Candidate& b) {
    return a.diff < b.diff || (a.diff == b.diff && a.i < b.i);
  });
  std::vector<bool> used_rgb(rgb.size()), used_depth(depth.size());
  std::vector<std::pair<Stamped, Stamped>> pairs;
  for (const auto& c : candidates) {
    if (used_rgb[c.i] || used_depth[c.j]) continue;
    used_rgb[c.i] = used_depth[c.j] = true;
    pairs.push_back({rgb[c.i], depth[c.j]});
  }
  std::sort(pairs.begin(), pairs.end(),
            [](const auto& a, const auto& b) { return a.first.t < b.first.t; });
  return pairs;
}

std::vector<std::pair<Stamped, Stamped>> ReadAssociations(const fs::path& path) {
  const std::string file = path.string();
  std::vector<std::pair<Stamped, Stamped>> pairs;
  for (const auto& line : DataLines(ReadTextFile(path))) {
    const auto f = SplitSpace(line.text);
    if (f.size() != 4) {
      throw InputError(file, line.number, "expected 't_rgb rgb_path t_depth depth_path'");
    }
    pairs.push_back({{ParseDouble(f[0], "rgb timestamp", file, line.number), f[1]},
                     {ParseDouble(f[2], "depth timestamp", file, line.number), f[3]}});
  }
  std::sort(pairs.begin(), pairs.end(),
            [](const auto& a, const auto& b) { return a.first.t < b.first.t; });
  return pairs;
}

struct GroundTruth {
  std::vector<double> t;
  std::vector<Rigid3d> cam_from_world;

  std::optional<Rigid3d> At(double time, double max_gap) const {
    if (t.empty() || time < t.front() || time > t.back()) return std::nullopt;
    const size_t hi = std::lower_bound(t.begin(), t.end(), time) - t.begin();
    if (t[hi] == time) return cam_from_world[hi];
    const size_t lo = hi - 1;
    if (t[hi] - t[lo] > max_gap) return std::nullopt;
    const double s = (time - t[lo]) / (t[hi] - t[lo]);
    return InterpolatePose(cam_from_world[lo], cam_from_world[hi], s);
  }
};

GroundTruth ReadGroundTruth(const fs::path& path) {
  if (!fs::is_regular_file(path)) throw InputError(path.string(), 0, "missing");
  const std::string file = path.string();
  std::vector<std::pair<double, Rigid3d>> samples;
  for (const auto& line : DataLines(ReadTextFile(path))) {
    const auto f = SplitSpace(line.text);
    if (f.size() != 8) throw InputError(file, line.number, "expected 'timestamp tx ty tz qx qy qz qw'");
    double v[8];
    for (int i = 0; i < 8; ++i) v[i] = ParseDouble(f[i], i == 0 ? "timestamp" : "pose value", file, line.number);
    const double qnorm = std::sqrt(v[4] * v[4] + v[5] * v[5] + v[6] * v[6] + v[7] * v[7]);
    if (qnorm < 1e-12) throw InputError(file, line.number, "quaternion has zero norm");
    samples.push_back({v[0], CamFromWorldFromTum(v[1], v[2], v[3], v[4], v[5], v[6], v[7])});
  }
  std::stable_sort(samples.begin(), samples.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  GroundTruth gt;
  for (const auto& [t, pose] : samples) {
    if (!gt.t.empty() && gt.t.back() == t) continue;  // duplicate stamp: keep the first
    gt.t.push_back(t);
    gt.cam_from_world.push_back(pose);
  }
  if (gt.t.empty()) throw InputError(file, 0, "no poses");
  return gt;
}

Camera ReadCameraFile(const fs::path& path) {
  if (!fs::is_regular_file(path)) throw InputError(path.string(), 0, "camera file missing");
  const auto lines = DataLines(ReadTextFile(path));
  if (lines.empty()) throw InputError(path.string(), 0, "no camera line");
  if (lines.size() > 1) {
    throw InputError(path.string(), lines[1].number, "expected a single camera line");
  }
  return ParseCameraLine(lines[0].text, path.string(), lines[0].number);
}

// Normalised rays (x, y, 1) of every pixel, row-major: undistorting is iterative,
// so it is done once for all frames.
std::vector<Eigen::Vector3d> PixelRays(const Camera& camera) {
  std::vector<Eigen::Vector3d> rays(static_cast<size_t>(camera.width) * camera.height);
  for (int y = 0; y < camera.height; ++y)
    for (int x = 0; x < camera.width; ++x)
      rays[static_cast<size_t>(y) * camera.width + x] = camera.CamFromImg(Eigen::Vector2d(x, y));
  return rays;
}

// The depth map `depth` (CV_32F metres) taken by `camera` at another instant, as the
// same camera sees it after `rgb_from_depth`: every reading is moved to where it
// projects (nearest pixel, the nearer surface kept). A pixel no reading lands on
// (rounding leaves some: the motion is not a whole-pixel shift) takes the reading
// that lands within 1 px of it and within 5 % of its neighbours' depth, if there is
// one; else it stays 0 (invalid), as at newly disoccluded surfaces.
cv::Mat AlignDepth(const cv::Mat& depth, const Camera& camera, const std::vector<Eigen::Vector3d>& rays,
                   const Rigid3d& rgb_from_depth) {
  const int w = depth.cols, h = depth.rows;
  cv::Mat out(h, w, CV_32FC1, cv::Scalar(0));
  auto project = [&](int x, int y, float z, Eigen::Vector2d* uv) {
    const Eigen::Vector3d p = rgb_from_depth * (rays[static_cast<size_t>(y) * w + x] * static_cast<double>(z));
    if (p.z() <= 1e-6) return 0.0;
    *uv = camera.ImgFromCam(p);
    return p.z();
  };
  for (int y = 0; y < h; ++y) {
    const float* row = depth.ptr<float>(y);
    for (int x = 0; x < w; ++x) {
      if (!(row[x] > 0)) continue;
      Eigen::Vector2d uv;
      const double z = project(x, y, row[x], &uv);
      if (z <= 0) continue;
      const int u = static_cast<int>(std::lround(uv.x())), v = static_cast<int>(std::lround(uv.y()));
      if (u < 0 || v < 0 || u >= w || v >= h) continue;
      float& target = out.at<float>(v, u);
      if (target == 0 || z < target) target = static_cast<float>(z);
    }
  }
  const Rigid3d depth_from_rgb = rgb_from_depth.Inverse();
  cv::Mat filled = out.clone();
  for (int v = 1; v + 1 < h; ++v) {
    for (int u = 1; u + 1 < w; ++u) {
      if (out.at<float>(v, u) > 0) continue;
      float guess = 0;
      for (int dv = -1; dv <= 1; ++dv)
        for (int du = -1; du <= 1; ++du) {
          const float n = out.at<float>(v + dv, u + du);
          if (n > 0 && (guess == 0 || n < guess)) guess = n;
        }
      if (guess == 0) continue;
      const Eigen::Vector3d p = depth_from_rgb * (rays[static_cast<size_t>(v) * w + u] * static_cast<double>(guess));
      if (p.z() <= 1e-6) continue;
      const Eigen::Vector2d s = camera.ImgFromCam(p);
      const int x = static_cast<int>(std::lround(s.x())), y = static_cast<int>(std::lround(s.y()));
      if (x < 0 || y < 0 || x >= w || y >= h || !(depth.at<float>(y, x) > 0)) continue;
      Eigen::Vector2d uv;
      const double z = project(x, y, depth.at<float>(y, x), &uv);
      if (z <= 0 || (uv - Eigen::Vector2d(u, v)).norm() > 1.0 || std::abs(z - guess) > 0.05 * guess) continue;
      filled.at<float>(v, u) = static_cast<float>(z);
    }
  }
  return filled;
}

void CopyFile(const fs::path& from, const fs::path& to) {
  if (!fs::is_regular_file(from)) throw InputError(from.string(), 0, "missing");
  fs::create_directories(to.parent_path());
  fs::copy_file(from, to, fs::copy_options::overwrite_existing);
}

// The RGB-D pairs: the dataset's associations, else the nearest depth of each RGB
// frame within options.max_association_s (the unpaired RGB frames are counted).
std::vector<std::pair<Stamped, Stamped>> PairFrames(const fs::path& in, const TumImportOptions& options,
                                                    TumImportReport* report) {
  std::vector<std::pair<Stamped, Stamped>> pairs;
  if (fs::exists(in / "associations.txt")) {
    pairs = ReadAssociations(in / "associations.txt");
  } else {
    const auto rgb = ReadStampedList(in / "rgb.txt");
    const auto depth = ReadStampedList(in / "depth.txt");
    pairs = Associate(rgb, depth, options.max_association_s);
    report->unpaired_rgb = static_cast<int>(rgb.size() - pairs.size());
  }
  return pairs;
}

// The pairs with groundtruth at their RGB time (shifted by the image delay); the
// others are counted as dropped. Throws InputError for two frames at one time.
std::vector<Frame> FramesWithGroundTruth(const fs::path& in, const std::vector<std::pair<Stamped, Stamped>>& pairs,
                                         const GroundTruth& gt, const TumImportOptions& options,
                                         TumImportReport* report) {
  std::vector<Frame> frames;
  std::set<int64_t> stamps;
  for (const auto& [rgb, depth] : pairs) {
    const auto pose = gt.At(rgb.t - options.image_delay_s, options.max_groundtruth_gap_s);
    if (!pose) {
      ++report->dropped_no_groundtruth;
      continue;
    }
    if (!stamps.insert(Microseconds(rgb.t)).second) {
      throw InputError((in / "rgb.txt").string(), 0,
                       fmt::format("two RGB frames share the timestamp {:.6f}", rgb.t));
    }
    frames.push_back({rgb.t, rgb.path, depth.path, *pose,
                      gt.At(depth.t - options.image_delay_s, options.max_groundtruth_gap_s)});
  }
  if (frames.empty()) {
    throw InputError(in.string(), 0, "no RGB-D frame with groundtruth to import");
  }
  return frames;
}

// The camera must describe the images: check the first one.
void CheckFirstImage(const fs::path& in, const Frame& first_frame, const Camera& camera) {
  const fs::path first = in / first_frame.rgb;
  const cv::Mat image = cv::imread(first.string(), cv::IMREAD_UNCHANGED);
  if (image.empty()) throw InputError(first.string(), 0, "cannot read image");
  if (image.cols != camera.width || image.rows != camera.height) {
    throw InputError(
        first.string(), 0,
        fmt::format("image is {}x{} but the camera says {}x{}", image.cols, image.rows, camera.width, camera.height));
  }
}

// The three kaptures' text content (sensors, records, trajectories); which frames
// went to the query side (is_query[i]).
struct SplitKaptures {
  Kapture mapping, query, query_gt;
  std::vector<int> is_query;
};
SplitKaptures SplitFrames(const std::vector<Frame>& frames, const Camera& camera, const TumImportOptions& options,
                          TumImportReport* report) {
  SplitKaptures split;
  Kapture& mapping = split.mapping;
  Kapture& query = split.query;
  Kapture& query_gt = split.query_gt;
  KaptureSensor cam{kCameraId, "tum_rgb", "camera", camera};
  KaptureSensor depth_sensor{kDepthId, "tum_depth_registered", "depth", camera};
  mapping.sensors = {{kCameraId, cam}, {kDepthId, depth_sensor}};
  query.sensors = {{kCameraId, cam}};
  query_gt.sensors = {{kCameraId, cam}, {kDepthId, depth_sensor}};
  std::vector<int>& is_query = split.is_query;
  is_query.assign(frames.size(), 0);
  for (size_t i = 0; i < frames.size(); ++i) {
    const Frame& frame = frames[i];
    const int64_t ts = Microseconds(frame.t_rgb);
    const bool q = options.query_every == 1 ||
                   (options.query_every > 0 && static_cast<int>(i % options.query_every) == options.query_every / 2);
    is_query[i] = q;
    const KaptureRecord image{ts, kCameraId, frame.rgb};
    const KaptureRecord depth{ts, kDepthId, DepthPathForImage(frame.rgb)};
    if (q) {
      query.records_camera.push_back(image);
      query_gt.records_camera.push_back(image);
      query_gt.records_depth.push_back(depth);
      query_gt.trajectories[{ts, kCameraId}] = frame.cam_from_world;
      ++report->query_frames;
    } else {
      mapping.records_camera.push_back(image);
      mapping.records_depth.push_back(depth);
      mapping.trajectories[{ts, kCameraId}] = frame.cam_from_world;
      ++report->mapping_frames;
    }
  }
  return split;
}

// The dataset's folders inside the staging folder.
struct ImportRoots {
  fs::path mapping, query, query_gt;
};

// One frame's files: its image, its depth in metres (aligned to the RGB camera when
// asked and possible) and its mask when the masks folder has one. Returns whether
// the depth was aligned and whether a mask was copied.
std::pair<bool, bool> ImportFrameFiles(const fs::path& in, const Frame& frame, bool is_query, const Camera& camera,
                                       const std::vector<Eigen::Vector3d>& rays, const ImportRoots& roots,
                                       const TumImportOptions& options) {
  bool aligned = false, masked = false;
  const fs::path depth_png = in / frame.depth;
  if (!fs::is_regular_file(depth_png)) throw InputError(depth_png.string(), 0, "missing");
  cv::Mat depth = ReadDepthPng16(depth_png.string(), options.depth_scale);
  if (depth.cols != camera.width || depth.rows != camera.height) {
    throw InputError(
        depth_png.string(), 0,
        fmt::format("depth is {}x{} but the camera says {}x{}", depth.cols, depth.rows, camera.width, camera.height));
  }
  if (options.align_depth && frame.depth_cam_from_world) {
    depth = AlignDepth(depth, camera, rays, frame.cam_from_world * frame.depth_cam_from_world->Inverse());
    aligned = true;
  }
  const std::string depth_path = DepthPathForImage(frame.rgb);
  const fs::path image_src = in / frame.rgb;
  if (is_query) {
    CopyFile(image_src, RecordsDataDir(roots.query) / frame.rgb);
    WriteKaptureDepth((RecordsDataDir(roots.query_gt) / depth_path).string(), depth);
  } else {
    CopyFile(image_src, RecordsDataDir(roots.mapping) / frame.rgb);
    WriteKaptureDepth((RecordsDataDir(roots.mapping) / depth_path).string(), depth);
  }
  if (!options.masks_dir.empty()) {
    // <masks>/<rgb path>.png, e.g. masks/rgb/<t>.png for rgb/<t>.jpg; frames without one show nobody.
    const fs::path mask_src = options.masks_dir / fs::path(frame.rgb).replace_extension(".png");
    if (fs::is_regular_file(mask_src)) {
      const cv::Mat mask = ReadMask16(mask_src.string());
      if (mask.cols != camera.width || mask.rows != camera.height)
        throw InputError(
            mask_src.string(), 0,
            fmt::format("mask is {}x{} but the camera says {}x{}", mask.cols, mask.rows, camera.width, camera.height));
      const fs::path root = is_query ? roots.query_gt : roots.mapping;
      const fs::path mask_out = MaskPath(root, frame.rgb);
      fs::create_directories(mask_out.parent_path());
      WriteMask16(mask_out.string(), mask);
      masked = true;
    }
  }
  return {aligned, masked};
}

}  // namespace

bool TumImportOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (query_every < 0) return fail("--query-every must be 0 (no queries), 1 (every frame) or >= 2");
  if (!masks_dir.empty() && !fs::is_directory(masks_dir))
    return fail("--masks " + masks_dir.string() + " is not a folder");
  if (!(max_association_s > 0)) return fail("max association difference must be > 0 s");
  if (!(max_groundtruth_gap_s > 0)) return fail("max groundtruth gap must be > 0 s");
  if (!(depth_scale > 0)) return fail("depth scale must be > 0");
  if (!std::isfinite(image_delay_s) || std::abs(image_delay_s) > 1.0)
    return fail("--image-delay must be a finite number of seconds within [-1, 1]");
  return true;
}

std::string TumImportReport::Summary() const {
  return fmt::format(
      "{} frames ({} mapping, {} query); {} dropped without groundtruth, {} RGB frames without depth; {} depth "
      "frames aligned to their RGB instant{}",
      frames, mapping_frames, query_frames, dropped_no_groundtruth, unpaired_rgb, depth_aligned,
      masks > 0 ? fmt::format("; {} person masks", masks) : std::string());
}

TumImportReport ImportTum(const fs::path& in, const fs::path& out, const TumImportOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError(why);
  if (!fs::is_directory(in)) throw InputError(in.string(), 0, "TUM folder not found");

  const Camera camera = ReadCameraFile(options.camera_file.empty() ? in / "camera.txt" : options.camera_file);
  TumImportReport report;
  const std::vector<std::pair<Stamped, Stamped>> pairs = PairFrames(in, options, &report);
  const GroundTruth gt = ReadGroundTruth(in / "groundtruth.txt");
  const std::vector<Frame> frames = FramesWithGroundTruth(in, pairs, gt, options, &report);
  CheckFirstImage(in, frames.front(), camera);

  StagingDir staging(out);
  const ImportRoots roots{staging.path() / "mapping", staging.path() / "query", staging.path() / "query_gt"};
  const SplitKaptures split = SplitFrames(frames, camera, options, &report);
  report.frames = report.mapping_frames + report.query_frames;

  std::atomic<int> masks_copied{0}, depth_aligned{0};
  const std::vector<Eigen::Vector3d> rays = options.align_depth ? PixelRays(camera) : std::vector<Eigen::Vector3d>();
  ProgressBar progress("import tum", frames.size());
  tbb::parallel_for(size_t(0), frames.size(), [&](size_t i) {
    const auto [aligned, masked] = ImportFrameFiles(in, frames[i], split.is_query[i], camera, rays, roots, options);
    depth_aligned += aligned;
    masks_copied += masked;
    progress.Tick();
  });
  progress.Finish();

  report.masks = masks_copied.load();
  report.depth_aligned = depth_aligned.load();
  WriteKapture(roots.mapping, split.mapping);
  WriteKapture(roots.query, split.query);
  WriteKapture(roots.query_gt, split.query_gt);
  staging.Commit();
  return report;
}

}  // namespace dnd
