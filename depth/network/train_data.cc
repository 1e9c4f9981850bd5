#include "depth/network/train_data.h"

#include <algorithm>
#include <numeric>
#include <random>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "core/depth_io.h"
#include "core/error.h"
#include "depth/depth_pipeline.h"
#include "depth/network/network_input.h"
#include "mapping/floor_plane.h"

namespace dnd {
namespace {

std::string SequenceOf(const std::string& image_path) {
  const auto slash = image_path.find('/');
  return slash == std::string::npos ? std::string() : image_path.substr(0, slash);
}

}  // namespace

TrainDataset::TrainDataset(const TrainDataOptions& options) : options_(options) {
  std::string why;
  if (!options.reproject.Check(&why)) throw InputError("reprojection options: " + why);
  if (options.inputs.empty() || options.inputs.size() != options.maps.size())
    throw InputError("training needs one map per input folder");
  if (!options.supervised.empty() && options.supervised.size() != options.inputs.size())
    throw InputError("--supervised needs one GT folder per input folder");
  for (size_t si = 0; si < options.inputs.size(); ++si) {
    Source src;
    src.input = options.inputs[si];
    if (!fs::is_directory(src.input)) throw InputError(src.input.string(), 0, "training input folder not found");
    src.kapture = ReadKapture(src.input);
    if (!src.kapture.HasTrajectories())
      throw InputError((src.input / "sensors" / "trajectories.txt").string(), 0,
                       "training needs poses (trajectories.txt)");
    if (!options.supervised.empty()) {
      src.supervised_dir = options.supervised[si];
      src.supervised = ReadKapture(src.supervised_dir);
      if (!src.supervised.HasDepth())
        throw InputError(src.supervised_dir.string(), 0, "--supervised needs a kapture with depth records");
    }
    src.map = MapBundle::Load(options.maps[si]);
    src.masks_root = fs::is_directory(src.input / "masks") ? src.input : options.maps[si];
    src.floor_in_world = src.map.floor_in_world;
    std::vector<KaptureRecord> records = src.kapture.records_camera;
    std::stable_sort(records.begin(), records.end(), [](const KaptureRecord& a, const KaptureRecord& b) {
      const std::string sa = SequenceOf(a.path), sb = SequenceOf(b.path);
      if (sa != sb) return sa < sb;
      if (a.sensor_id != b.sensor_id) return a.sensor_id < b.sensor_id;
      return a.timestamp < b.timestamp;
    });
    for (const auto& r : records)
      if (!src.kapture.CamFromWorld(r))
        throw InputError((src.input / "sensors" / "records_camera.txt").string(), 0,
                         "image " + r.path + " has no pose in trajectories.txt");
    const size_t base = records_.size();
    for (const auto& r : records) records_.push_back({si, r});
    for (size_t i = base; i < records_.size();) {
      size_t j = i;
      while (j < records_.size() && SequenceOf(records_[j].record.path) == SequenceOf(records_[i].record.path) &&
             records_[j].record.sensor_id == records_[i].record.sensor_id)
        ++j;
      ++num_sequences_;
      for (size_t k = i + 1; k + 1 < j; ++k) targets_.push_back({k - 1, k, k + 1});
      i = j;
    }
    sources_.push_back(std::move(src));
  }
  if (targets_.empty()) throw InputError("no training sequence has three consecutive frames");
  for (Source& src : sources_) src.reprojector = std::make_unique<MapReprojector>(src.map);
}

std::shared_ptr<const TrainFrame> TrainDataset::Frame(size_t index) const {
  if (options_.cache) {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = frames_.find(index);
    if (it != frames_.end()) return it->second;
  }
  const Source& src = sources_[records_[index].source];
  const KaptureRecord& record = records_[index].record;
  const Camera& camera = src.kapture.Sensor(record.sensor_id).camera;
  const cv::Size size(options_.width, options_.height);
  auto frame = std::make_shared<TrainFrame>();
  cv::Mat image = ReadImage(RecordPath(src.input, record).string());
  if (image.cols != camera.width || image.rows != camera.height)
    throw InputError(RecordPath(src.input, record).string(), 0,
                     fmt::format("image is {}x{}, its sensor says {}x{}", image.cols, image.rows,
                                 camera.width, camera.height));
  frame->rgb = NetworkImage(image, size);
  frame->cam_from_world = *src.kapture.CamFromWorld(record);
  // A recording without masks of its own takes its map's mover masks (dnd map's
  // transient test), stored in the same layout.
  cv::Mat mask = ReadMaskIfPresent(src.masks_root, record.path);
  if (mask.empty()) mask = cv::Mat(camera.height, camera.width, CV_16U, cv::Scalar(0));
  SparsePrior prior = src.reprojector->Reproject(camera, frame->cam_from_world, options_.reproject);
  if (options_.prior_occluders.source == OccluderMaskSource::kGt) {
    RemovePriorInsideMask(&prior.depth, mask);
  } else {
    // Exactly what the query side does: DepthPipeline::Run's input, then the
    // network completer's removal of the prior inside the person mask.
    OccluderMasks people;
    people.mask = mask;
    OccluderFilterResult filtered;
    CompletionInput input = PrepareCompletionInput(image, camera, frame->cam_from_world, prior, people,
                                                   options_.prior_occluders, PeopleOptions{}, &filtered);
    if (!input.person_mask.empty()) RemovePriorInsideMask(&input.sparse_depth, input.person_mask);
    prior.depth = input.sparse_depth;
  }
  frame->sparse = ResizeSparseDepth(prior.depth, size);
  frame->ids = ResizeInstanceMask(mask, size);
  if (frame->ids.type() != CV_16U) frame->ids.convertTo(frame->ids, CV_16U);
  const Camera scaled = camera.Scaled(options_.width, options_.height);
  frame->K = scaled.CalibrationMatrix();
  if (!src.supervised_dir.empty()) {
    const KaptureRecord* depth_record = src.supervised.DepthRecordForImagePath(record.path);
    if (!depth_record)
      throw InputError(src.supervised_dir.string(), 0, "no GT depth for image " + record.path);
    // The depth sensor's own size: MVS depth is written at its working size.
    const Camera& depth_camera = src.supervised.Sensor(depth_record->sensor_id).camera;
    const bool own_size = depth_camera.width > 0 && depth_camera.height > 0;
    cv::Mat gt = ReadKaptureDepth(RecordPath(src.supervised_dir, *depth_record).string(),
                                  own_size ? depth_camera.width : camera.width,
                                  own_size ? depth_camera.height : camera.height);
    cv::resize(gt, frame->gt, size, 0, 0, cv::INTER_NEAREST);
  }
  if (options_.cache) {
    std::lock_guard<std::mutex> lock(mutex_);
    frames_[index] = frame;
  }
  return frame;
}

cv::Mat TrainDataset::Flow(size_t from, size_t to) const {
  const auto key = std::make_pair(from, to);
  if (options_.cache) {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = flows_.find(key);
    if (it != flows_.end()) return it->second;
  }
  auto gray = [&](size_t i) {
    cv::Mat g, g8;
    cv::cvtColor(Frame(i)->rgb, g, cv::COLOR_RGB2GRAY);
    g.convertTo(g8, CV_8U, 255.0);
    return g8;
  };
  cv::Mat flow;
  auto dis = cv::DISOpticalFlow::create(cv::DISOpticalFlow::PRESET_MEDIUM);
  dis->calc(gray(from), gray(to), flow);  // gray_from(p) ~ gray_to(p + flow(p))
  if (options_.cache) {
    std::lock_guard<std::mutex> lock(mutex_);
    flows_[key] = flow;
  }
  return flow;
}

TrainSample TrainDataset::Sample(size_t index) const {
  const auto& t = targets_.at(index);
  TrainSample sample;
  sample.target = Frame(t[1]);
  sample.sources = {Frame(t[0]), Frame(t[2])};
  const Rigid3d world_from_target = sample.target->cam_from_world.Inverse();
  for (int s = 0; s < 2; ++s) {
    sample.source_from_target[s] = (sample.sources[s]->cam_from_world * world_from_target).ToMatrix4();
    if (options_.flow) sample.flow[s] = Flow(t[1], t[s == 0 ? 0 : 2]);
  }
  sample.up_in_cam = sample.target->cam_from_world.RotationMatrix() * options_.up_in_world.normalized();
  if (const auto& floor = sources_[records_[t[1]].source].floor_in_world)
    sample.floor_in_cam = (sample.target->cam_from_world * *floor).Coefficients();
  return sample;
}

BatchLoader::BatchLoader(const TrainDataset& dataset, int batch_size, int threads, uint64_t seed, int queue_size)
    : dataset_(dataset), batch_size_(batch_size), seed_(seed), queue_size_(std::max(1, queue_size)) {
  order_.resize(dataset.size());
  std::iota(order_.begin(), order_.end(), 0);
  std::mt19937_64 rng(seed_);
  std::shuffle(order_.begin(), order_.end(), rng);
  for (int i = 0; i < std::max(1, threads); ++i) threads_.emplace_back([this] { Worker(); });
}

BatchLoader::~BatchLoader() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  for (auto& t : threads_) t.join();
}

void BatchLoader::Worker() {
  try {
    while (true) {
      std::vector<size_t> indices;
      uint64_t ticket = 0;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        cv_.wait(lock, [&] { return stop_ || next_ticket_ < expected_ + queue_size_; });
        if (stop_) return;
        ticket = next_ticket_++;
        for (int i = 0; i < batch_size_; ++i) {
          if (cursor_ == order_.size()) {
            // New epoch, new seeded permutation.
            ++epoch_;
            std::mt19937_64 rng(seed_ + epoch_);
            std::shuffle(order_.begin(), order_.end(), rng);
            cursor_ = 0;
          }
          indices.push_back(order_[cursor_++]);
        }
      }
      std::vector<TrainSample> batch;
      for (size_t i : indices) batch.push_back(dataset_.Sample(i));
      {
        std::lock_guard<std::mutex> lock(mutex_);
        queue_[ticket] = std::move(batch);
      }
      cv_.notify_all();
    }
  } catch (...) {
    std::lock_guard<std::mutex> lock(mutex_);
    error_ = std::current_exception();
    cv_.notify_all();
  }
}

std::vector<TrainSample> BatchLoader::Next() {
  std::unique_lock<std::mutex> lock(mutex_);
  cv_.wait(lock, [&] { return queue_.count(expected_) || error_; });
  if (!queue_.count(expected_)) std::rethrow_exception(error_);
  auto batch = std::move(queue_[expected_]);
  queue_.erase(expected_++);
  cv_.notify_all();
  return batch;
}

}  // namespace dnd
