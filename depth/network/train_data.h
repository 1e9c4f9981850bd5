#pragma once
// Training data for the completion network from venue recordings (DESIGN.md §4:
// DATASET/train is kapture video sequences with poses and optional person masks,
// no depth; without masks of its own, a recording takes its map's mover masks). Each sample is a target frame with its
// t-1 and t+1 neighbours of the same sequence (sequence = first component of the image path), at the network's internal
// resolution: image, the map's sparse prior made on the fly with its MapReprojector (person pixels removed), person
// instance ids, pinhole intrinsics, relative poses and DIS optical flow (Kroeger et al. ECCV 2016) target -> neighbour.
// OpenCV / kapture / map side of training; no libtorch here.
#include <array>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/fs.h"
#include "core/plane3d.h"
#include "core/rigid3.h"
#include "datasets/kapture.h"
#include "depth/people/occluder_filter.h"
#include "depth/reproject_map.h"
#include "mapping/map_bundle.h"

namespace dnd {

struct TrainDataOptions {
  // Recordings and the map of their venue, pairwise (several venues may be mixed).
  std::vector<fs::path> inputs;    // DATASET/train folders (kapture with trajectories)
  std::vector<fs::path> maps;      // map bundle directory of each input
  std::vector<fs::path> supervised;  // optional: per input a kapture with GT depth (upper bound)
  int width = 320;                 // network input, pixels
  int height = 240;
  Eigen::Vector3d up_in_world = Eigen::Vector3d::UnitZ();  // venue up axis (synthetic venue: +z)
  ReprojectOptions reproject;      // the sparse prior
  // How people leave the training prior. kAppearance (default): the query-time
  // filter (map colour vs image), whose misses leave background points on people,
  // as at inference, so that the network learns to overrule them; kGt: the
  // training masks (a clean prior the query side never sees). The masks feed
  // the losses either way.
  OccluderFilterOptions prior_occluders;
  bool flow = true;                // compute DIS flow (FSC); off saves time when FSC is off
  bool cache = true;               // keep decoded frames and flows in memory after first use
};

struct TrainFrame {
  cv::Mat rgb;          // CV_32FC3 RGB [0,1], network size
  cv::Mat sparse;       // CV_32F metres, occluded points removed (TrainDataOptions::prior_occluders)
  cv::Mat ids;          // CV_16U person instance ids
  cv::Mat gt;           // CV_32F metres or empty
  Eigen::Matrix3d K;    // pinhole intrinsics at network size (distortion ignored)
  Rigid3d cam_from_world;
};

struct TrainSample {
  std::shared_ptr<const TrainFrame> target;
  std::array<std::shared_ptr<const TrainFrame>, 2> sources;  // t-1, t+1
  std::array<cv::Mat, 2> flow;                // CV_32FC2 target pixel -> source pixel (empty if off)
  std::array<Eigen::Matrix4d, 2> source_from_target;
  Eigen::Vector3d up_in_cam;
  // The map's floor n . X + d = 0 (n unit up) in the target camera, when the map
  // has one (manifest "floor_plane"): NSC's plane.
  std::optional<Eigen::Vector4d> floor_in_cam;
};

class TrainDataset {
 public:
  // Reads the kapture and the map. Throws InputError on a missing/malformed input,
  // frames without poses, or no sequence with three consecutive frames.
  explicit TrainDataset(const TrainDataOptions& options);
  size_t size() const { return targets_.size(); }
  size_t num_frames() const { return records_.size(); }
  size_t num_sequences() const { return num_sequences_; }
  // Thread-safe.
  TrainSample Sample(size_t index) const;

 private:
  std::shared_ptr<const TrainFrame> Frame(size_t record) const;
  cv::Mat Flow(size_t from, size_t to) const;

  struct Source {
    fs::path input, supervised_dir;
    fs::path masks_root;  // where masks/<image>.png are read: the input, or its map when the input has none
    Kapture kapture, supervised;
    MapBundle map;
    std::unique_ptr<MapReprojector> reprojector;  // of `map`, made once sources_ no longer moves
    std::optional<Plane3d> floor_in_world;
  };
  struct Record {
    size_t source;
    KaptureRecord record;
  };
  TrainDataOptions options_;
  std::vector<Source> sources_;
  std::vector<Record> records_;   // per source sorted by sequence, then timestamp
  std::vector<std::array<size_t, 3>> targets_;  // (t-1, t, t+1) record indices
  size_t num_sequences_ = 0;
  mutable std::mutex mutex_;
  mutable std::map<size_t, std::shared_ptr<const TrainFrame>> frames_;
  mutable std::map<std::pair<size_t, size_t>, cv::Mat> flows_;
};

// Background threads that draw batches of samples in a seeded random order
// (a new permutation per epoch) into a bounded queue; batches come out in the
// same order whatever the thread count.
class BatchLoader {
 public:
  BatchLoader(const TrainDataset& dataset, int batch_size, int threads, uint64_t seed, int queue_size = 4);
  ~BatchLoader();
  // Blocks until the next batch is ready. Rethrows a loader thread's exception.
  std::vector<TrainSample> Next();

 private:
  void Worker();
  const TrainDataset& dataset_;
  int batch_size_;
  uint64_t seed_;
  size_t queue_size_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::map<uint64_t, std::vector<TrainSample>> queue_;  // ticket -> batch
  uint64_t next_ticket_ = 0;   // handed to the next worker
  uint64_t expected_ = 0;      // returned by the next Next(): batches come out in seeded order
  std::vector<size_t> order_;
  size_t cursor_ = 0;
  uint64_t epoch_ = 0;
  bool stop_ = false;
  std::exception_ptr error_;
  std::vector<std::thread> threads_;
};

}  // namespace dnd
