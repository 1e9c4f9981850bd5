// GenerateSyntheticVenue: options, scene assembly, parallel rendering of all
// frames and the kapture / scene.json output.
#include "datasets/synth_venue.h"

#include <fmt/format.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <mutex>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <set>

#include "core/depth_io.h"
#include "core/error.h"
#include "core/progress.h"
#include "core/timer.h"
#include "datasets/kapture.h"
#include "datasets/synth/noise.h"
#include "datasets/synth/renderer.h"
#include "datasets/synth/synth_scene.h"

namespace dnd {

std::string SynthPresetToString(SynthPreset preset) {
  switch (preset) {
    case SynthPreset::kTiny:
      return "tiny";
    case SynthPreset::kSmall:
      return "small";
    case SynthPreset::kVenue:
      return "venue";
  }
  return "tiny";
}

SynthPreset SynthPresetFromString(const std::string& name) {
  if (name == "tiny") return SynthPreset::kTiny;
  if (name == "small") return SynthPreset::kSmall;
  if (name == "venue") return SynthPreset::kVenue;
  throw InputError("unknown synth preset '" + name + "' (expected tiny, small or venue)");
}

SynthOptions SynthOptions::Resolved() const {
  SynthOptions o = *this;
  struct Defaults {
    int w, h;
    double length, width;
    int mapping, query, train_seq, train_frames, people, mapping_people;
  };
  const Defaults d = preset == SynthPreset::kTiny    ? Defaults{320, 240, 16, 10, 40, 15, 2, 20, 20, 2}
                     : preset == SynthPreset::kSmall ? Defaults{640, 480, 24, 14, 120, 40, 3, 30, 45, 3}
                                                     : Defaults{640, 480, 40, 24, 320, 120, 6, 60, 160, 6};
  if (o.width <= 0) o.width = d.w;
  if (o.height <= 0) o.height = d.h;
  if (o.horizontal_fov_deg <= 0) o.horizontal_fov_deg = 64.0;
  if (o.hall_length <= 0) o.hall_length = d.length;
  if (o.hall_width <= 0) o.hall_width = d.width;
  if (o.mapping_frames < 0) o.mapping_frames = d.mapping;
  if (o.query_frames < 0) o.query_frames = d.query;
  if (o.query_frames_per_run <= 0) o.query_frames_per_run = 5;
  if (o.train_sequences < 0) o.train_sequences = d.train_seq;
  if (o.train_frames < 0) o.train_frames = d.train_frames;
  if (o.train_fps <= 0) o.train_fps = 15.0;
  if (o.mapping_fps <= 0) o.mapping_fps = 1.0;
  if (o.people < 0) o.people = d.people;
  if (o.mapping_people < 0) o.mapping_people = std::min(d.mapping_people, o.people);
  return o;
}

bool SynthOptions::Check(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (width < 32 || height < 32 || width > 4096 || height > 4096) return fail("image size must be 32..4096 pixels");
  if (horizontal_fov_deg < 20 || horizontal_fov_deg > 120) return fail("horizontal_fov_deg must be in [20, 120]");
  if (hall_length < 14 || hall_width < 9 || hall_length > 200 || hall_width > 200)
    return fail("hall must be at least 14 x 9 m (and at most 200 m a side)");
  if (mapping_frames < 1) return fail("mapping_frames must be >= 1");
  if (query_frames < 0 || train_sequences < 0 || train_frames < 0) return fail("frame counts must be >= 0");
  if (train_sequences > 99) return fail("at most 99 train sequences");
  if (train_fps < 1 || train_fps > 60) return fail("train_fps must be in [1, 60]");
  if (mapping_fps < 0.1 || mapping_fps > 60) return fail("mapping_fps must be in [0.1, 60]");
  if (people < 0 || people > 60000) return fail("people must be in [0, 60000] (16-bit masks)");
  if (mapping_people < 0 || mapping_people > people) return fail("mapping_people must be in [0, people]");
  if (noise_sigma < 0 || noise_sigma > 50) return fail("noise_sigma must be in [0, 50] levels");
  if (exposure_jitter < 0 || exposure_jitter >= 1) return fail("exposure_jitter must be in [0, 1)");
  if (motion_blur_samples < 1 || motion_blur_samples > 31 || motion_blur_samples % 2 == 0)
    return fail("motion_blur_samples must be odd, 1..31");
  if (exposure_time_s < 0 || exposure_time_s > 0.2) return fail("exposure_time_s must be in [0, 0.2]");
  if (png_compression < 0 || png_compression > 9) return fail("png_compression must be 0..9");
  return true;
}

std::string SynthSummary::OneLine() const {
  return fmt::format(
      "synth: {} mapping + {} query + {} train frames ({}x{}), {} people; query crowd {:.1f}% person pixels, "
      "{:.1f} people in view, {:.0f}% of query frames with people; train crowd {:.1f}%; {:.1f} s ({:.0f} ms/frame)",
      mapping_frames, query_frames, train_frames, width, height, people, query_person_pixels_percent,
      mean_people_in_query_view, query_frames_with_people_percent, train_person_pixels_percent, seconds, ms_per_frame);
}

std::string SynthSummary::ToJson() const {
  nlohmann::json j;
  j["out_dir"] = out_dir.string();
  j["width"] = width;
  j["height"] = height;
  j["mapping_frames"] = mapping_frames;
  j["query_frames"] = query_frames;
  j["train_frames"] = train_frames;
  j["train_sequences"] = train_sequences;
  j["people"] = people;
  j["query_person_pixels_percent"] = query_person_pixels_percent;
  j["train_person_pixels_percent"] = train_person_pixels_percent;
  j["query_frames_with_people_percent"] = query_frames_with_people_percent;
  j["mean_people_in_query_view"] = mean_people_in_query_view;
  j["seconds"] = seconds;
  j["ms_per_frame"] = ms_per_frame;
  return j.dump(2);
}

namespace synth {

SynthScene BuildSynthScene(const SynthOptions& options) {
  SynthScene scene;
  scene.options = options;
  VenueParams params;
  params.length = options.hall_length;
  params.width = options.hall_width;
  scene.venue = BuildVenue(params, options.seed);
  scene.crowd = MakeCrowd(scene.venue, options.people, options.seed);
  const double f = 0.5 * options.width / std::tan(0.5 * options.horizontal_fov_deg * M_PI / 180.0);
  const double cx = 0.5 * (options.width - 1), cy = 0.5 * (options.height - 1);
  if (options.distortion) {
    scene.camera = Camera::FromModel("OPENCV", options.width, options.height, {f, f, cx, cy, -0.12, 0.03, 4e-4, -3e-4});
  } else {
    scene.camera = Camera::Pinhole(options.width, options.height, f, f, cx, cy);
  }
  scene.mapping = MappingRun(scene.venue, options.mapping_frames, options.mapping_fps, options.seed);
  scene.query = QueryRuns(scene.venue, options.query_frames, options.query_frames_per_run, options.seed);
  for (int s = 0; s < options.train_sequences; ++s)
    scene.train.push_back(TrainSequence(scene.venue, s, options.train_frames, options.train_fps, options.seed));
  return scene;
}

std::vector<PersonState> PeopleAt(const SynthScene& scene, double time_s, int active,
                                  const Eigen::Vector3d& camera_center) {
  std::vector<PersonState> people;
  const int n = std::min<int>(active, static_cast<int>(scene.crowd.size()));
  people.reserve(n);
  for (int i = 0; i < n; ++i) {
    PersonState s = PersonAt(scene.crowd[i], time_s);
    if ((s.position - camera_center.head<2>()).norm() < 0.6) continue;
    people.push_back(std::move(s));
  }
  return people;
}

}  // namespace synth

namespace {

using synth::CameraFrame;
using synth::PersonState;
using synth::SynthScene;

enum class Part { kMapping, kQuery, kTrain };

struct Job {
  Part part;
  const CameraFrame* frame;
  const CameraFrame* prev;  // neighbours for motion blur (may be null)
  const CameraFrame* next;
  uint32_t key;
};

struct FrameStats {
  int64_t person_pixels = 0;
  int64_t pixels = 0;
  int visible_people = 0;
  std::vector<nlohmann::json> people;
};

nlohmann::json PoseJson(const Rigid3d& cam_from_world) {
  const auto& q = cam_from_world.rotation;
  const auto& t = cam_from_world.translation;
  return {{"qw", q.w()}, {"qx", q.x()}, {"qy", q.y()}, {"qz", q.z()}, {"tx", t.x()}, {"ty", t.y()}, {"tz", t.z()}};
}

nlohmann::json Vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

void WritePng(const fs::path& path, const cv::Mat& image, int compression) {
  fs::create_directories(path.parent_path());
  if (!cv::imwrite(path.string(), image, {cv::IMWRITE_PNG_COMPRESSION, compression}))
    throw InputError(path.string(), 0, "cannot write image");
}

// Sparse LiDAR-like depth: 16 scan lines spread over the image rows, every pixel along each line.
cv::Mat LidarFromDepth(const cv::Mat& depth) {
  cv::Mat out = cv::Mat::zeros(depth.size(), CV_32FC1);
  for (int k = 0; k < 16; ++k) {
    const int row = static_cast<int>(std::lround((k + 0.5) * depth.rows / 16.0 - 0.5));
    depth.row(row).copyTo(out.row(row));
  }
  return out;
}

nlohmann::json SceneJson(const SynthScene& scene, const std::vector<Job>& jobs, const std::vector<FrameStats>& stats) {
  const synth::Venue& v = scene.venue;
  nlohmann::json j;
  j["format"] = "dnd-synth-scene";
  j["version"] = 1;
  j["preset"] = SynthPresetToString(scene.options.preset);
  j["seed"] = scene.options.seed;
  j["units"] = "metres";
  j["up"] = {0, 0, 1};
  j["floor_z"] = 0.0;
  j["conventions"] =
      "World z up, main floor z = 0, metres. Poses cam_from_world (x_cam = R x_world + t), camera looks along +z, "
      "image y down, OpenCV pixel centres. Depth = z-depth float32. Masks 16-bit, value = person id. Planes are "
      "axis-aligned rectangles {p : p[axis] = offset, min <= p <= max}, normal facing into the hall; boxes are solid "
      "axis-aligned boxes. People bodies: datasets/synth/people.h PersonAt(spec, time_s).";
  j["hall"] = {{"min", Vec(Eigen::Vector3d::Zero())}, {"max", Vec(v.size)}};
  nlohmann::json planes = nlohmann::json::array();
  for (const auto& r : v.rects) {
    Eigen::Vector3d n = Eigen::Vector3d::Zero();
    n[r.axis] = r.value <= 1e-9 ? 1.0 : -1.0;
    planes.push_back({{"name", r.name},
                      {"axis", r.axis},
                      {"normal", Vec(n)},
                      {"offset", r.value},
                      {"min", Vec(r.min)},
                      {"max", Vec(r.max)},
                      {"material", synth::MaterialName(r.material)}});
  }
  j["planes"] = planes;
  nlohmann::json boxes = nlohmann::json::array();
  for (const auto& b : v.boxes)
    boxes.push_back(
        {{"name", b.name}, {"min", Vec(b.min)}, {"max", Vec(b.max)}, {"material", synth::MaterialName(b.material)}});
  j["boxes"] = boxes;
  j["walkable"] = {{"min", {v.walkable.min().x(), v.walkable.min().y()}},
                   {"max", {v.walkable.max().x(), v.walkable.max().y()}}};
  nlohmann::json lights = nlohmann::json::array();
  for (const auto& l : v.lights) lights.push_back(Vec(l.position));
  j["lights"] = lights;
  j["cameras"] = {{"cam0",
                   {{"model", CameraModelToString(scene.camera.model)},
                    {"width", scene.camera.width},
                    {"height", scene.camera.height},
                    {"params", scene.camera.params}}}};
  nlohmann::json specs = nlohmann::json::array();
  for (const auto& p : scene.crowd) {
    nlohmann::json path = nlohmann::json::array();
    for (const auto& q : p.path) path.push_back({q.x(), q.y()});
    specs.push_back({{"id", p.id},
                     {"height", p.height},
                     {"girth", p.girth},
                     {"speed", p.speed},
                     {"stride", p.stride},
                     {"phase0", p.phase0},
                     {"idle_heading", p.idle_heading},
                     {"seed", p.seed},
                     {"path", path}});
  }
  j["people_specs"] = specs;
  j["mapping_people"] = scene.options.mapping_people;
  nlohmann::json frames = nlohmann::json::array();
  for (size_t i = 0; i < jobs.size(); ++i) {
    const Job& job = jobs[i];
    const char* part = job.part == Part::kMapping ? "mapping" : job.part == Part::kQuery ? "query" : "train";
    frames.push_back({{"part", part},
                      {"image", job.frame->image_path},
                      {"timestamp", job.frame->timestamp},
                      {"time_s", job.frame->time_s},
                      {"cam_from_world", PoseJson(job.frame->cam_from_world)},
                      {"people", stats[i].people}});
  }
  j["frames"] = frames;
  return j;
}

// The dataset's folders inside the staging folder.
struct DatasetRoots {
  fs::path mapping, query, gt, train, train_gt;
  explicit DatasetRoots(const fs::path& root)
      : mapping(root / "mapping"),
        query(root / "query"),
        gt(root / "query_gt"),
        train(root / "train"),
        train_gt(root / "train_gt") {}
};

// Every frame to render, in output order, each with its run neighbours and a key that
// seeds its noise (unique over the runs).
std::vector<Job> MakeJobs(const SynthScene& scene) {
  std::vector<Job> jobs;
  auto add_run = [&jobs](Part part, const std::vector<CameraFrame>& run, uint32_t key_base) {
    for (size_t i = 0; i < run.size(); ++i)
      jobs.push_back({part, &run[i], i > 0 ? &run[i - 1] : nullptr, i + 1 < run.size() ? &run[i + 1] : nullptr,
                      key_base + static_cast<uint32_t>(i)});
  };
  add_run(Part::kMapping, scene.mapping, 0);
  add_run(Part::kQuery, scene.query, 1000000);
  for (size_t s = 0; s < scene.train.size(); ++s)
    add_run(Part::kTrain, scene.train[s], 2000000 + 10000 * static_cast<uint32_t>(s));
  return jobs;
}

// Handheld frames (query, train): motion blur over the exposure, from sub-frames at
// poses interpolated towards the run's neighbours. Replaces view->radiance.
void BlurOverExposure(const SynthScene& scene, const synth::Renderer& renderer, const SynthOptions& options,
                      const Job& job, int active, const Eigen::Vector3d& center, synth::RenderedView* view) {
  const CameraFrame& f = *job.frame;
  const int k = options.motion_blur_samples;
  cv::Mat sum = view->radiance.clone();
  for (int s = 0; s < k; ++s) {
    const double offset = options.exposure_time_s * (static_cast<double>(s) / (k - 1) - 0.5);
    if (s == k / 2) continue;
    const CameraFrame* other = offset < 0 ? job.prev : job.next;
    Rigid3d pose = f.cam_from_world;
    if (other) {
      const double dt = std::fabs(other->time_s - f.time_s);
      pose = InterpolatePose(f.cam_from_world, other->cam_from_world, std::min(1.0, std::fabs(offset) / dt));
    }
    const auto sub_people = synth::PeopleAt(scene, f.time_s + offset, active, center);
    sum += renderer.Render(pose, sub_people).radiance;
  }
  view->radiance = sum / static_cast<double>(k);
}

// The frame's image, depth and masks where its part keeps them.
void WriteFrameFiles(const DatasetRoots& roots, const SynthOptions& options, const Job& job,
                     const synth::RenderedView& view, const cv::Mat& bgr) {
  const CameraFrame& f = *job.frame;
  const int compression = static_cast<int>(options.png_compression);
  const std::string depth_path = DepthPathForImage(f.image_path);
  switch (job.part) {
    case Part::kMapping:
      WritePng(RecordsDataDir(roots.mapping) / f.image_path, bgr, compression);
      WriteKaptureDepth((RecordsDataDir(roots.mapping) / depth_path).string(), view.depth);
      if (options.mapping_masks) WriteMask16(MaskPath(roots.mapping, f.image_path).string(), view.mask);
      if (options.lidar) {
        std::string lidar_path = depth_path;
        lidar_path.insert(lidar_path.size() - 6, ".lidar");
        WriteKaptureDepth((RecordsDataDir(roots.mapping) / lidar_path).string(), LidarFromDepth(view.depth));
      }
      break;
    case Part::kQuery:
      WritePng(RecordsDataDir(roots.query) / f.image_path, bgr, compression);
      WriteKaptureDepth((RecordsDataDir(roots.gt) / depth_path).string(), view.depth);
      WriteMask16(MaskPath(roots.gt, f.image_path).string(), view.mask);
      break;
    case Part::kTrain:
      WritePng(RecordsDataDir(roots.train) / f.image_path, bgr, compression);
      WriteMask16(MaskPath(roots.train, f.image_path).string(), view.mask);
      if (options.train_depth) WriteKaptureDepth((RecordsDataDir(roots.train_gt) / depth_path).string(), view.depth);
      break;
  }
}

// What scene.json and the summary say of a frame: its person pixels and who is seen.
FrameStats StatsOf(const synth::RenderedView& view, const std::vector<PersonState>& people) {
  FrameStats st;
  st.pixels = static_cast<int64_t>(view.mask.total());
  st.person_pixels = cv::countNonZero(view.mask);
  std::set<int> visible;
  for (int y = 0; y < view.mask.rows; ++y) {
    const uint16_t* m = view.mask.ptr<uint16_t>(y);
    for (int x = 0; x < view.mask.cols; ++x)
      if (m[x]) visible.insert(m[x]);
  }
  st.visible_people = static_cast<int>(visible.size());
  for (const PersonState& p : people)
    st.people.push_back({{"id", p.id},
                         {"position", {p.position.x(), p.position.y(), 0.0}},
                         {"heading", p.heading},
                         {"height", p.height},
                         {"visible", visible.count(p.id) > 0}});
  return st;
}

// Renders, writes and describes one frame (called from many threads at once).
FrameStats RenderJob(const SynthScene& scene, const synth::Renderer& renderer, const SynthOptions& options,
                     const DatasetRoots& roots, const Job& job, uint32_t seed32) {
  const CameraFrame& f = *job.frame;
  const int active = job.part == Part::kMapping ? options.mapping_people : options.people;
  const Eigen::Vector3d center = CameraCenterInWorld(f.cam_from_world);
  const std::vector<PersonState> people = synth::PeopleAt(scene, f.time_s, active, center);
  synth::RenderedView view = renderer.Render(f.cam_from_world, people);

  // Handheld frames: motion blur over the exposure and exposure changes.
  double gain = 1.0;
  if (job.part != Part::kMapping) {
    if (options.exposure_jitter > 0)
      gain = 1.0 + options.exposure_jitter * (2.0 * synth::HashUnit(synth::Hash3(seed32, job.key, 77)) - 1.0);
    if (options.motion_blur_samples > 1 && options.exposure_time_s > 0)
      BlurOverExposure(scene, renderer, options, job, active, center, &view);
  }
  const cv::Mat bgr = synth::ToBgr8(view.radiance, gain, options.noise_sigma, seed32, job.key);
  WriteFrameFiles(roots, options, job, view, bgr);
  return StatsOf(view, people);
}

// The kapture text files of every part (sensors, records, trajectories).
void WriteKaptures(const SynthScene& scene, const SynthOptions& options, const std::vector<Job>& jobs,
                   const DatasetRoots& roots) {
  KaptureSensor cam;
  cam.id = "cam0";
  cam.name = "synthetic camera";
  cam.type = "camera";
  cam.camera = scene.camera;
  KaptureSensor depth_sensor = cam;
  depth_sensor.id = "cam0_depth";
  depth_sensor.name = "synthetic GT depth";
  depth_sensor.type = "depth";
  KaptureSensor lidar_sensor = depth_sensor;
  lidar_sensor.id = "cam0_lidar";
  lidar_sensor.name = "synthetic 16-line lidar";

  Kapture mapping, query, gt, train, train_gt;
  mapping.sensors[cam.id] = cam;
  mapping.sensors[depth_sensor.id] = depth_sensor;
  if (options.lidar) mapping.sensors[lidar_sensor.id] = lidar_sensor;
  query.sensors[cam.id] = cam;
  gt.sensors[cam.id] = cam;
  gt.sensors[depth_sensor.id] = depth_sensor;
  train.sensors[cam.id] = cam;
  train_gt.sensors[cam.id] = cam;
  train_gt.sensors[depth_sensor.id] = depth_sensor;
  for (const Job& job : jobs) {
    const CameraFrame& f = *job.frame;
    const KaptureRecord image{f.timestamp, "cam0", f.image_path};
    const KaptureRecord depth{f.timestamp, "cam0_depth", DepthPathForImage(f.image_path)};
    const auto key = std::make_pair(f.timestamp, std::string("cam0"));
    switch (job.part) {
      case Part::kMapping:
        mapping.records_camera.push_back(image);
        mapping.records_depth.push_back(depth);
        if (options.lidar) {
          std::string lidar_path = depth.path;
          lidar_path.insert(lidar_path.size() - 6, ".lidar");
          mapping.records_depth.push_back({f.timestamp, "cam0_lidar", lidar_path});
        }
        mapping.trajectories[key] = f.cam_from_world;
        break;
      case Part::kQuery:
        query.records_camera.push_back(image);
        gt.records_camera.push_back(image);
        gt.records_depth.push_back(depth);
        gt.trajectories[key] = f.cam_from_world;
        break;
      case Part::kTrain:
        train.records_camera.push_back(image);
        train.trajectories[key] = f.cam_from_world;
        train_gt.records_camera.push_back(image);
        train_gt.records_depth.push_back(depth);
        train_gt.trajectories[key] = f.cam_from_world;
        break;
    }
  }
  WriteKapture(roots.mapping, mapping);
  WriteKapture(roots.query, query);
  WriteKapture(roots.gt, gt);
  if (!scene.train.empty()) WriteKapture(roots.train, train);
  if (!scene.train.empty() && options.train_depth) WriteKapture(roots.train_gt, train_gt);
}

// The run's summary: sizes, and how much of the query and train frames people cover.
SynthSummary Summarise(const SynthScene& scene, const SynthOptions& options, const fs::path& out_dir,
                       const std::vector<Job>& jobs, const std::vector<FrameStats>& stats) {
  SynthSummary summary;
  summary.out_dir = out_dir;
  summary.width = options.width;
  summary.height = options.height;
  summary.mapping_frames = static_cast<int>(scene.mapping.size());
  summary.query_frames = static_cast<int>(scene.query.size());
  summary.train_sequences = static_cast<int>(scene.train.size());
  for (const auto& s : scene.train) summary.train_frames += static_cast<int>(s.size());
  summary.people = options.people;
  int64_t qp = 0, qn = 0, tp = 0, tn = 0;
  int with_people = 0, visible_sum = 0;
  for (size_t i = 0; i < jobs.size(); ++i) {
    if (jobs[i].part == Part::kQuery) {
      qp += stats[i].person_pixels;
      qn += stats[i].pixels;
      with_people += stats[i].visible_people > 0;
      visible_sum += stats[i].visible_people;
    } else if (jobs[i].part == Part::kTrain) {
      tp += stats[i].person_pixels;
      tn += stats[i].pixels;
    }
  }
  summary.query_person_pixels_percent = qn ? 100.0 * qp / qn : 0.0;
  summary.train_person_pixels_percent = tn ? 100.0 * tp / tn : 0.0;
  summary.query_frames_with_people_percent = summary.query_frames ? 100.0 * with_people / summary.query_frames : 0.0;
  summary.mean_people_in_query_view =
      summary.query_frames ? static_cast<double>(visible_sum) / summary.query_frames : 0.0;
  return summary;
}

}  // namespace

SynthSummary GenerateSyntheticVenue(const SynthOptions& raw_options, const fs::path& out_dir) {
  const Timer timer;
  const SynthOptions options = raw_options.Resolved();
  std::string why;
  if (!options.Check(&why)) throw InputError("synth options: " + why);
  const SynthScene scene = synth::BuildSynthScene(options);
  const synth::Renderer renderer(&scene.venue, scene.camera);

  StagingDir staging(out_dir);
  const fs::path root = staging.path();
  const DatasetRoots roots(root);
  const std::vector<Job> jobs = MakeJobs(scene);
  std::vector<FrameStats> stats(jobs.size());
  const uint32_t seed32 = static_cast<uint32_t>(options.seed ^ (options.seed >> 32));
  ProgressBar progress("synth: rendering", jobs.size());
  tbb::parallel_for(tbb::blocked_range<size_t>(0, jobs.size(), 1), [&](const tbb::blocked_range<size_t>& range) {
    for (size_t ji = range.begin(); ji != range.end(); ++ji) {
      stats[ji] = RenderJob(scene, renderer, options, roots, jobs[ji], seed32);
      progress.Tick();
    }
  });
  progress.Finish();
  WriteKaptures(scene, options, jobs, roots);
  WriteTextFile(root / "scene.json", SceneJson(scene, jobs, stats).dump(1));
  SynthSummary summary = Summarise(scene, options, out_dir, jobs, stats);
  staging.Commit();
  summary.seconds = timer.ElapsedMs() / 1000.0;
  summary.ms_per_frame = jobs.empty() ? 0.0 : timer.ElapsedMs() / jobs.size();
  return summary;
}

}  // namespace dnd
