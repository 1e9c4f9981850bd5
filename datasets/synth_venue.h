#pragma once
// The synthetic crowded venue (`dnd synth`): a deterministic CPU ray caster of a
// station/mall-like hall with walking articulated people, written in dnd's
// dataset layout (DESIGN.md §4):
//   OUT/mapping/   kapture: cam0 images, trajectories, GT depth (cam0_depth, .depth),
//                  masks/ (few or no people); optional sparse LiDAR-like depth (cam0_lidar)
//   OUT/query/     kapture: sensors + records_camera + images only
//   OUT/query_gt/  kapture: trajectories, records_camera, records_depth + .depth, masks/
//   OUT/train/     kapture video sequences seqNN/NNNNNN.png: images, trajectories, masks/, no depth
//   OUT/scene.json the analytic geometry (planes, boxes), people per frame, cameras
// Conventions: world z is up, the main floor is z = 0 (the platform and its steps
// are higher), metres; poses are cam_from_world; depth is z-depth float32;
// masks are 16-bit, k = person id k (stable across frames), 0 = background;
// timestamps are integer microseconds. The same options (seed included) give
// the same bytes, whatever the thread count.
#include <cstdint>
#include <string>

#include "core/fs.h"

namespace dnd {

enum class SynthPreset { kTiny, kSmall, kVenue };
std::string SynthPresetToString(SynthPreset preset);  // "tiny", "small", "venue"
// Throws InputError on an unknown name.
SynthPreset SynthPresetFromString(const std::string& name);

struct SynthOptions {
  SynthPreset preset = SynthPreset::kTiny;
  uint64_t seed = 0;  // fixes layout, textures, people, trajectories and noise

  // Everything below: negative / zero = the preset's default (see Resolved()).
  int width = 0, height = 0;        // pixels: 320x240 tiny, 640x480 small/venue
  double horizontal_fov_deg = 0.0;  // 64 degrees
  double hall_length = 0.0;         // metres along x: 16 tiny, 24 small, 40 venue
  double hall_width = 0.0;          // metres along y: 10 tiny, 14 small, 24 venue
  int mapping_frames = -1;          // 40 tiny, 120 small, 320 venue
  // Mapping frames per second of the scene clock (the people walk on; the robot's
  // loop is the same whatever the rate): 1. A higher rate moves the people less
  // between frames, as a video recording does, so that SfM triangulates them.
  double mapping_fps = 0.0;
  int query_frames = -1;            // 15 tiny, 40 small, 120 venue
  int query_frames_per_run = -1;    // consecutive query frames per handheld walk: 5
  int train_sequences = -1;         // 2 tiny, 3 small, 6 venue
  int train_frames = -1;            // frames per train sequence: 20 tiny, 30 small, 60 venue
  double train_fps = 0.0;           // 15 frames per second (allowed 1..60)
  int people = -1;                  // pedestrians during query/train: 20 tiny, 45 small, 160 venue
  int mapping_people = -1;          // of those, present during mapping: 2 tiny, 3 small, 6 venue

  // Sensor model (query and train frames; the mapping rig is calibrated and steady).
  double noise_sigma = 1.0;       // Gaussian pixel noise, 8-bit levels (0 = off), all frames
  double exposure_jitter = 0.0;   // relative gain change per frame, uniform in +-jitter (0 = off)
  int motion_blur_samples = 1;    // sub-frames averaged over the exposure (1 = off, odd)
  double exposure_time_s = 0.03;  // exposure for motion blur, seconds
  bool distortion = false;        // OPENCV model with radial/tangential distortion instead of PINHOLE
  bool lidar = false;             // sparse 16-line LiDAR-like depth in mapping/ (sensor cam0_lidar)
  bool train_depth = false;       // GT depth of the train frames in train_gt/ (supervised upper bounds, metric labels)
  // Person masks of the mapping run (mapping/masks/). Off: the mapping run comes as a
  // real venue recording does, without them, and the map must find its people itself.
  bool mapping_masks = true;
  double png_compression = 1;     // PNG level 0-9 (speed vs. size; bytes stay deterministic)

  // A copy with every preset default filled in.
  SynthOptions Resolved() const;
  // Checks the resolved options; false with a reason when out of range.
  bool Check(std::string* why) const;
};

struct SynthSummary {
  fs::path out_dir;
  int width = 0, height = 0;
  int mapping_frames = 0, query_frames = 0, train_frames = 0, train_sequences = 0;
  int people = 0;
  // Crowd density like the DnD paper's dataset table: percentage of pixels that
  // are people, over all query (resp. train) frames, and the share of query
  // frames showing at least one person.
  double query_person_pixels_percent = 0.0;
  double train_person_pixels_percent = 0.0;
  double query_frames_with_people_percent = 0.0;
  double mean_people_in_query_view = 0.0;  // persons with at least one visible pixel
  double seconds = 0.0;
  double ms_per_frame = 0.0;  // rendering + writing, wall clock

  std::string OneLine() const;
  std::string ToJson() const;
};

// Renders and writes the dataset to `out_dir` (replaced atomically: built in a
// staging directory and renamed into place, so a failure leaves nothing half
// written). Throws InputError when the options fail Check() or the folder
// cannot be written.
SynthSummary GenerateSyntheticVenue(const SynthOptions& options, const fs::path& out_dir);

}  // namespace dnd
