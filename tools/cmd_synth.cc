// `dnd synth`: render the built-in synthetic crowded venue into a dataset folder.
#include <iostream>

#include "core/error.h"
#include "datasets/synth_venue.h"
#include "tools/commands.h"

namespace dnd {

void AddSynthCommand(CLI::App& app) {
  CLI::App* sub = app.add_subcommand(
      "synth", "Render the built-in synthetic crowded venue (mapping/query/query_gt/train + scene.json)");
  sub->footer(
      "A station/mall-like hall (tiled floor, shop fronts, posters, pillars, kiosks, benches,\n"
      "turnstiles, a raised platform with steps, some plain low-texture walls) with walking\n"
      "articulated people, ray-cast on the CPU with exact ground truth. Output (DESIGN.md §4):\n"
      "  DIR/mapping/   kapture: robot-height run, images + poses + GT depth (cam0_depth) + masks/\n"
      "  DIR/query/     kapture: handheld query frames, images and sensors only\n"
      "  DIR/query_gt/  kapture: the queries' poses, GT z-depth (.depth) and person masks/\n"
      "  DIR/train/     kapture: crowded video sequences seqNN/ with poses and masks/, no depth\n"
      "  DIR/scene.json analytic planes and boxes, people per frame, camera (z up, floor z = 0)\n"
      "Presets: tiny (40+15 frames at 320x240, 2x20 train, seconds), small (640x480),\n"
      "venue (hundreds of 640x480 frames, crowds of 20+ in view). The same --seed gives the\n"
      "same bytes. DIR is replaced atomically.\n"
      "Example: dnd synth --preset tiny --seed 1 --out /tmp/tiny");
  auto preset = std::make_shared<std::string>("tiny");
  auto out = std::make_shared<std::string>();
  auto options = std::make_shared<SynthOptions>();
  auto threads = std::make_shared<int>(0);
  auto json = std::make_shared<bool>(false);
  sub->add_option("--preset", *preset, "Scene size: tiny | small | venue")
      ->check(CLI::IsMember({"tiny", "small", "venue"}))
      ->capture_default_str();
  sub->add_option("--seed", options->seed, "Random seed (layout, textures, people, trajectories, noise)")
      ->capture_default_str();
  sub->add_option("--out", *out, "Output dataset folder (replaced)")->required();
  sub->add_flag("--train-depth", options->train_depth,
                "Also write the train frames' GT depth in train_gt/ (kapture with depth records: for "
                "dnd train --supervised and dnd train-segmenter --scale-depth)");
  sub->add_flag("--no-mapping-masks", [options](std::int64_t) { options->mapping_masks = false; },
                "Write no person masks for the mapping run, as real venue recordings come (the map's\n"
                "transient test then finds the mapping run's people itself)");
  sub->add_flag("--lidar", options->lidar, "Also write sparse 16-line LiDAR-like GT depth in mapping/ (cam0_lidar)");
  sub->add_option("--threads", *threads, "Worker threads (0 = all cores)")->capture_default_str();
  sub->add_option("--width", options->width, "Image width in pixels (default: preset's)");
  sub->add_option("--height", options->height, "Image height in pixels (default: preset's)");
  sub->add_option("--mapping-frames", options->mapping_frames, "Mapping frames (default: preset's)");
  sub->add_option("--mapping-fps", options->mapping_fps,
                  "Mapping frames per second of the scene clock, 0.1..60 (default 1; the robot's loop does not change, "
                  "the people move less between frames)");
  sub->add_option("--hall-length", options->hall_length,
                  "Hall extent along x, metres, 14..200 (default: preset's: 16 tiny, 24 small, 40 venue). The layout, "
                  "the mapping robot's loop and the walkers' area follow the hall; with --mapping-frames it grows the "
                  "venue rather than the run's density");
  sub->add_option("--hall-width", options->hall_width,
                  "Hall extent along y, metres, 9..200 (default: preset's: 10 tiny, 14 small, 24 venue)");
  sub->add_option("--query-frames", options->query_frames, "Query frames (default: preset's)");
  sub->add_option("--train-sequences", options->train_sequences, "Train video sequences (default: preset's)");
  sub->add_option("--train-frames", options->train_frames, "Frames per train sequence (default: preset's)");
  sub->add_option("--train-fps", options->train_fps, "Train video frame rate, 1..60 (default 15)");
  sub->add_option("--people", options->people, "Pedestrians during query/train (default: preset's)");
  sub->add_option("--mapping-people", options->mapping_people, "Pedestrians during mapping (default: preset's)");
  sub->add_option("--noise", options->noise_sigma, "Pixel noise sigma, 8-bit levels (0 = off)")->capture_default_str();
  sub->add_option("--exposure-jitter", options->exposure_jitter,
                  "Per-frame exposure gain change of query/train frames, +-fraction (0 = off)")
      ->capture_default_str();
  sub->add_option("--blur-samples", options->motion_blur_samples,
                  "Motion blur: odd number of sub-frames over the exposure of query/train frames (1 = off)")
      ->capture_default_str();
  sub->add_option("--exposure-time", options->exposure_time_s, "Exposure time for motion blur, seconds")
      ->capture_default_str();
  sub->add_flag("--distortion", options->distortion, "OPENCV camera with lens distortion instead of PINHOLE");
  sub->add_flag("--json", *json, "Print the summary as JSON instead of one line");
  sub->callback([=] {
    ApplyThreads(*threads);
    SynthOptions o = *options;
    o.preset = SynthPresetFromString(*preset);
    std::string why;
    if (!o.Resolved().Check(&why)) throw InputError("--preset " + *preset + ": " + why);
    const SynthSummary summary = GenerateSyntheticVenue(o, *out);
    std::cout << (*json ? summary.ToJson() : summary.OneLine()) << "\n";
  });
}

}  // namespace dnd
