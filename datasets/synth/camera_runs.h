#pragma once
// Camera trajectories through the synthetic venue:
//  - the mapping run: a robot-height camera driving slowly around the hall's
//    obstacle-free loop, its heading sweeping left and right so that every wall,
//    pillar and kiosk is seen from several directions (dense coverage);
//  - query runs: short handheld-like walks at other heights, headings and tilts,
//    anywhere on the floor (some far from the mapping loop), sampled sparsely;
//  - train sequences: handheld video walks (10-30 fps) with gait sway.
// Poses are cam_from_world; camera z looks forward, y down in the image.
#include <cstdint>
#include <string>
#include <vector>

#include "core/rigid3.h"
#include "datasets/synth/venue.h"

namespace dnd::synth {

struct CameraFrame {
  std::string image_path;  // relative to records_data, e.g. "seq00/000012.png"
  int64_t timestamp = 0;   // microseconds, increasing within a run set
  double time_s = 0.0;     // scene clock that poses the people
  Rigid3d cam_from_world;
};

// cam_from_world for a camera at `center` with yaw (radians, 0 = +x, pi/2 = +y),
// pitch (positive looks up) and roll (positive turns the image clockwise).
Rigid3d LookPose(const Eigen::Vector3d& center, double yaw, double pitch, double roll);

// `fps` frames per second of the scene clock (the robot's path does not depend on it).
std::vector<CameraFrame> MappingRun(const Venue& venue, int frames, double fps, uint64_t seed);
std::vector<CameraFrame> QueryRuns(const Venue& venue, int frames, int frames_per_run, uint64_t seed);
// `sequence` names the first path component (seqNN) and offsets the clock.
std::vector<CameraFrame> TrainSequence(const Venue& venue, int sequence, int frames, double fps, uint64_t seed);

}  // namespace dnd::synth
