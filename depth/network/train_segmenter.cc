#include "depth/network/train_segmenter.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <fstream>
#include <map>
#include <random>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <tbb/parallel_for.h>
#include <torch/torch.h>

#include "core/depth_io.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/progress.h"
#include "datasets/kapture.h"
#include "depth/network/model_io.h"
#include "depth/network/network_input.h"
#include "depth/network/segmenter_net.h"
#include "depth/network/tensor_convert.h"
#include "depth/people/internal/person_head.h"

namespace dnd {
namespace {

struct Frame {
  cv::Mat rgb;     // CV_32FC3 in [0,1], the net's input size
  // CV_32FC4: person 0/1, boundary between two people 0/1, log(head width / image
  // width) of the pixel's person, and whether that label is valid 0/1.
  cv::Mat target;
};

// A whole head (HeadScaleLabels): the widest row within this many widths of the
// mask's top (0.5 for a disc; a head cut a fifth of its width at a side: 0.625),
// and its disc this much covered by the person's pixels.
constexpr double kMaxHeadRowOffset = 0.62;
constexpr double kMinHeadDiscCover = 0.92;

// Person pixels within 2 px of another person's pixels (instance ids differ).
cv::Mat InstanceBoundaries(const cv::Mat& instances) {
  const cv::Mat kernel = cv::getStructuringElement(cv::MORPH_RECT, {5, 5});
  cv::Mat max_id, min_id, background_high = instances.clone();
  background_high.setTo(65535, instances == 0);
  cv::dilate(instances, max_id, kernel);
  cv::erode(background_high, min_id, kernel);
  return (instances > 0) & ((max_id != instances) | (min_id != instances));
}

}  // namespace

// The scale labels at the mask's resolution: every pixel of a person whose head is
// whole in the image gets log(head width / image width); the others are not valid.
// Whole: below the top border, off the side borders, at least 4 px wide, and shaped
// like a whole head: the disc of the measured width that hangs from the mask's top
// row, centred on the widest run, is covered by the person's own pixels, and the
// widest row lies about half a width below the top (a head cut at a side is
// narrower than it is deep there). Touching another person is no reason to refuse
// a head: the near people, whose heads overlap those behind them, are the ones a
// wrong width hurts most, and refusing them left the labels with almost no wide
// heads (5 of 427 over 40 px in one training venue, 7 of 633 with this test).
// The label does not change under the crops and flips of training, nor with the
// resolution.
void HeadScaleLabels(const cv::Mat& instances, cv::Mat* log_scale, cv::Mat* valid) {
  const int w = instances.cols, h = instances.rows;
  struct Rows {
    int top = -1;
    std::vector<int> width;  // longest run per row from `top`
    std::vector<int> start;  // its first column
  };
  std::map<int, Rows> rows;
  for (int y = 0; y < h; ++y) {
    const uint16_t* id = instances.ptr<uint16_t>(y);
    for (int x = 0; x < w;) {
      int end = x + 1;
      while (end < w && id[end] == id[x]) ++end;
      if (id[x] > 0) {
        Rows& r = rows[id[x]];
        if (r.top < 0) r.top = y;
        r.width.resize(y - r.top + 1, 0);
        r.start.resize(y - r.top + 1, 0);
        if (end - x > r.width[y - r.top]) r.width[y - r.top] = end - x, r.start[y - r.top] = x;
      }
      x = end;
    }
  }
  std::map<int, float> label;
  for (const auto& [id, r] : rows) {
    const PersonHead head = MeasureHead(r.width, r.top);
    if (r.top == 0 || head.width_px < 4) continue;
    bool whole = true;
    for (int y = r.top; y <= head.last_row && whole; ++y) {
      const uint16_t* row = instances.ptr<uint16_t>(y);
      if (row[0] == id || row[w - 1] == id) whole = false;
    }
    const double radius = 0.5 * head.width_px;
    if (whole && head.row - r.top + 0.5 > kMaxHeadRowOffset * head.width_px) whole = false;
    if (whole) {
      const double cx = r.start[head.row - r.top] + radius - 0.5, cy = r.top + radius - 0.5;
      const double inner = std::max(radius - 0.5, 1.0);
      int inside = 0, covered = 0;
      for (int y = std::max(0, static_cast<int>(cy - inner)); y <= std::min(h - 1, static_cast<int>(cy + inner) + 1); ++y)
        for (int x = std::max(0, static_cast<int>(cx - inner)); x <= std::min(w - 1, static_cast<int>(cx + inner) + 1); ++x) {
          if ((x - cx) * (x - cx) + (y - cy) * (y - cy) > inner * inner) continue;
          ++inside;
          covered += instances.at<uint16_t>(y, x) == id;
        }
      whole = inside > 0 && covered >= kMinHeadDiscCover * inside;
    }
    if (whole) label[id] = static_cast<float>(std::log(static_cast<double>(head.width_px) / w));
  }
  *log_scale = cv::Mat::zeros(instances.size(), CV_32F);
  *valid = cv::Mat::zeros(instances.size(), CV_32F);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      if (auto it = label.find(instances.at<uint16_t>(y, x)); it != label.end()) {
        log_scale->at<float>(y, x) = it->second;
        valid->at<float>(y, x) = 1.f;
      }
}

void MetricScaleLabels(const cv::Mat& instances, const cv::Mat& depth, double fx, double head_width,
                       cv::Mat* log_scale, cv::Mat* valid) {
  if (instances.size() != depth.size() || depth.type() != CV_32F)
    throw InputError(fmt::format("metric scale labels: depth must be CV_32F {}x{} like the mask", instances.cols,
                                 instances.rows));
  *log_scale = cv::Mat::zeros(instances.size(), CV_32F);
  *valid = cv::Mat::zeros(instances.size(), CV_32F);
  const double log_numerator = std::log(fx * head_width / instances.cols);
  for (int y = 0; y < instances.rows; ++y)
    for (int x = 0; x < instances.cols; ++x) {
      const float z = depth.at<float>(y, x);
      if (instances.at<uint16_t>(y, x) == 0 || !(z > 0) || !std::isfinite(z)) continue;
      log_scale->at<float>(y, x) = static_cast<float>(log_numerator - std::log(z));
      valid->at<float>(y, x) = 1.f;
    }
}

namespace {

// Every camera record of a kapture with its mask, resized to the net's input as
// inference does. With `depth_root`, scale labels come from its GT depth.
// With `missing_mask_is_empty` a frame without a mask file shows nobody (a map's
// mover masks exist only where the transient test found something).
std::vector<Frame> LoadFrames(const fs::path& images_root, const fs::path& masks_root, const cv::Size& size,
                              const fs::path& depth_root, double head_width, bool missing_mask_is_empty = false) {
  const Kapture kapture = ReadKapture(images_root);
  if (kapture.records_camera.empty()) throw InputError(images_root.string(), 0, "no camera records to train on");
  Kapture depth_kapture;
  if (!depth_root.empty()) {
    depth_kapture = ReadKapture(depth_root);
    if (!depth_kapture.HasDepth()) throw InputError(depth_root.string(), 0, "no depth records for the scale labels");
  }
  std::vector<Frame> frames(kapture.records_camera.size());
  tbb::parallel_for(size_t(0), frames.size(), [&](size_t i) {
    const KaptureRecord& record = kapture.records_camera[i];
    const fs::path mask_path = MaskPath(masks_root, record.path);
    const bool has_mask = fs::exists(mask_path);
    if (!has_mask && !missing_mask_is_empty)
      throw InputError(mask_path.string(), 0, "person mask of " + record.path + " not found (training needs masks)");
    const cv::Mat image = ReadImage(RecordPath(images_root, record).string());
    frames[i].rgb = NetworkImage(image, size);
    cv::Mat full = has_mask ? ReadMask16(mask_path.string()) : cv::Mat::zeros(image.rows, image.cols, CV_16UC1);
    if (full.type() != CV_16U) full.convertTo(full, CV_16U);
    cv::Mat log_scale, valid;
    if (depth_root.empty()) {
      HeadScaleLabels(full, &log_scale, &valid);
    } else {
      const KaptureRecord* depth_record = depth_kapture.DepthRecordForImagePath(record.path);
      if (!depth_record) throw InputError(depth_root.string(), 0, "no GT depth for image " + record.path);
      const Camera& camera = kapture.Sensor(record.sensor_id).camera;
      const cv::Mat depth =
          ReadKaptureDepth(RecordPath(depth_root, *depth_record).string(), full.cols, full.rows);
      MetricScaleLabels(full, depth, camera.FocalX() * full.cols / camera.width, head_width, &log_scale, &valid);
    }
    cv::Mat instances = ResizeInstanceMask(full, size);
    if (instances.type() != CV_16U) instances.convertTo(instances, CV_16U);
    cv::resize(log_scale, log_scale, size, 0, 0, cv::INTER_NEAREST);
    cv::resize(valid, valid, size, 0, 0, cv::INTER_NEAREST);
    cv::Mat person, boundary;
    cv::Mat(instances > 0).convertTo(person, CV_32F, 1.0 / 255.0);
    InstanceBoundaries(instances).convertTo(boundary, CV_32F, 1.0 / 255.0);
    valid.setTo(0, instances == 0);
    cv::merge(std::vector<cv::Mat>{person, boundary, log_scale, valid}, frames[i].target);
  });
  return frames;
}

// The frame magnified by `zoom` about a random point (a nearer camera: people
// larger and cut by the borders), at the frame's size. The head-width label is
// relative to the image width, so it grows by the zoom too.
void Zoom(const Frame& frame, double zoom, std::mt19937_64& rng, cv::Mat* rgb, cv::Mat* target) {
  const cv::Size size = frame.rgb.size();
  const cv::Size big(static_cast<int>(std::lround(size.width * zoom)), static_cast<int>(std::lround(size.height * zoom)));
  std::uniform_int_distribution<int> x0(0, big.width - size.width), y0(0, big.height - size.height);
  const cv::Rect roi(x0(rng), y0(rng), size.width, size.height);
  cv::Mat big_rgb, big_target;
  cv::resize(frame.rgb, big_rgb, big, 0, 0, cv::INTER_LINEAR);
  // Nearest: the labels are 0/1 and per-person values, never blended across people.
  cv::resize(frame.target, big_target, big, 0, 0, cv::INTER_NEAREST);
  *rgb = big_rgb(roi).clone();
  *target = big_target(roi).clone();
  std::vector<cv::Mat> channels;
  cv::split(*target, channels);
  channels[2] += std::log(zoom);
  cv::merge(channels, *target);
}

// A random crop, flipped half the time, with a per-channel gain and an offset (the
// venue's lighting and the cameras' exposure vary); magnified first with
// probability `zoom_share`, by a log-uniform factor in [1, max_zoom].
void Augment(const Frame& frame, const cv::Size& crop, double max_zoom, double zoom_share, std::mt19937_64& rng,
             cv::Mat* rgb, cv::Mat* target) {
  std::uniform_real_distribution<double> unit01(0, 1);
  cv::Mat source_rgb = frame.rgb, source_target = frame.target;
  if (max_zoom > 1 && unit01(rng) < zoom_share) {
    const double zoom = std::exp(unit01(rng) * std::log(max_zoom));
    Zoom(frame, zoom, rng, &source_rgb, &source_target);
  }
  std::uniform_int_distribution<int> x0(0, source_rgb.cols - crop.width), y0(0, source_rgb.rows - crop.height);
  const cv::Rect roi(x0(rng), y0(rng), crop.width, crop.height);
  *rgb = source_rgb(roi).clone();
  *target = source_target(roi).clone();
  if (rng() & 1) {
    cv::flip(*rgb, *rgb, 1);
    cv::flip(*target, *target, 1);
  }
  std::uniform_real_distribution<double> gain(0.8, 1.2), offset(-0.06, 0.06), unit(0, 1);
  const double o = offset(rng);
  const cv::Scalar g(gain(rng), gain(rng), gain(rng));
  cv::multiply(*rgb, g, *rgb);
  *rgb += cv::Scalar(o, o, o);
  // Real cameras blur (motion, focus) and add noise; rendered frames are sharp and clean.
  if (unit(rng) < 0.5) cv::GaussianBlur(*rgb, *rgb, {0, 0}, 0.3 + 1.2 * unit(rng));
  if (unit(rng) < 0.5) {
    cv::Mat noise(rgb->size(), rgb->type());
    cv::randn(noise, cv::Scalar::all(0), cv::Scalar::all(0.01 + 0.02 * unit(rng)));
    *rgb += noise;
  }
  cv::min(cv::max(*rgb, 0.0), 1.0, *rgb);
}

// Weight-space ensembling (WiSE-FT, Wortsman et al., CVPR 2022): the fine-tuned
// weights mixed back towards the model they started from. A venue's recording
// teaches its own look and people, but only from its own cameras; the mix keeps
// what the starting model knew of other cameras (nearer people, other heights).
void BlendTowardsInit(const fs::path& init_path, double init_share, PersonSegmenterNet net) {
  PersonSegmenterNet init = LoadPersonSegmenter(init_path);
  // A head the init lacks (a scale output added by this training) has nothing to mix with.
  if (init->config.ToJson() != net->config.ToJson())
    throw InputError(init_path.string(), 0, "--keep-init needs an init model with the same outputs as the trained one");
  PersonSegmenterNet init_like(net->config);
  CopySegmenterWeights(init, init_like);  // the init's weights in net's architecture (its outputs)
  torch::NoGradGuard no_grad;
  auto blend = [&](torch::OrderedDict<std::string, torch::Tensor> into,
                   torch::OrderedDict<std::string, torch::Tensor> from) {
    for (auto& item : into) {
      torch::Tensor& value = item.value();
      if (!value.is_floating_point()) continue;  // counters (BatchNorm's batches tracked)
      value.mul_(1 - init_share).add_(from[item.key()].to(value.device()), init_share);
    }
  };
  blend(net->named_parameters(true), init_like->named_parameters(true));
  blend(net->named_buffers(true), init_like->named_buffers(true));
}

torch::Tensor DiceLoss(const torch::Tensor& probability, const torch::Tensor& target) {
  const auto intersection = (probability * target).sum();
  return 1 - (2 * intersection + 1) / (probability.sum() + target.sum() + 1);
}

}  // namespace

bool TrainSegmenterOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& msg) {
    if (why) *why = msg;
    return false;
  };
  if (inputs.empty() && maps.empty()) return fail("at least one --input or --input-map is needed");
  if (val_images.size() != val_masks.size()) return fail("--val-images and --val-masks must pair up");
  if (out.empty()) return fail("--out is needed");
  if (steps < 1 || batch < 1) return fail("steps and batch must be >= 1");
  if (crop_width % 16 || crop_height % 16 || crop_width < 32 || crop_height < 32)
    return fail("crop size must be >= 32 and a multiple of 16");
  if (crop_width > input_width || crop_height > input_height) return fail("crop must fit in the input size");
  if (!(learning_rate > 0) || !(positive_weight > 0)) return fail("learning rate and positive weight must be > 0");
  if (!(max_zoom >= 1 && max_zoom <= 4)) return fail("max zoom must be in [1, 4]");
  if (!(zoom_share >= 0 && zoom_share <= 1)) return fail("zoom share must be in [0, 1]");
  if (!(person_threshold > 0 && person_threshold < 1)) return fail("the person threshold must be in (0, 1)");
  if (!(keep_init_share >= 0 && keep_init_share <= 1)) return fail("the init share kept must be in [0, 1]");
  if (keep_init_share > 0 && init.empty()) return fail("keeping a share of the init weights needs --init");
  if (!(scale_weight >= 0)) return fail("scale weight must be >= 0");
  if (!scale_depth.empty() && scale_depth.size() != inputs.size())
    return fail("give one --scale-depth folder per --input");
  if (!scale_depth.empty() && !scale) return fail("--scale-depth labels the scale output: add --scale");
  if (!(label_head_width > 0)) return fail("label head width must be > 0");
  if (architecture_from_init && init.empty()) return fail("architecture_from_init needs an --init model");
  if (architecture_from_init) return true;
  SegmenterConfig config;
  config.width = width;
  config.input_width = input_width;
  config.input_height = input_height;
  return config.Check(why);
}

std::string TrainSegmenterReport::Summary() const {
  std::string s = fmt::format("segmenter: {} steps on {} frames in {:.0f} s; loss {:.4f} -> {:.4f}; train IoU {:.3f}",
                              steps, frames, seconds, first_loss, last_loss, train_iou);
  if (val_frames > 0)
    s += fmt::format("; held-out ({} frames) IoU {:.3f}, precision {:.3f}, recall {:.3f}", val_frames, val.Iou(),
                     val.Precision(), val.Recall());
  if (val_scale_error >= 0) s += fmt::format(", head-width error {:.1f} % (median)", 100 * (std::exp(val_scale_error) - 1));
  return s;
}

MaskOverlap ScoreSegmenter(const PersonSegmenter& segmenter, const fs::path& images_root, const fs::path& masks_root,
                           int64_t* frames, std::vector<float>* scale_errors) {
  const Kapture kapture = ReadKapture(images_root);
  MaskOverlap overlap;
  for (const KaptureRecord& record : kapture.records_camera) {
    const fs::path mask_path = MaskPath(masks_root, record.path);
    if (!fs::exists(mask_path)) throw InputError(mask_path.string(), 0, "person mask of " + record.path + " not found");
    const cv::Mat image = ReadImage(RecordPath(images_root, record).string());
    cv::Mat truth = ReadMask16(mask_path.string());
    const PersonProbabilities probabilities = segmenter.Predict(image);
    overlap.Add(InstancesFromProbabilities(probabilities, segmenter.options()), truth);
    if (scale_errors && !probabilities.head_width.empty() && truth.size() == image.size()) {
      if (truth.type() != CV_16U) truth.convertTo(truth, CV_16U);
      cv::Mat log_scale, valid;
      HeadScaleLabels(truth, &log_scale, &valid);
      for (int y = 0; y < truth.rows; ++y)
        for (int x = 0; x < truth.cols; ++x)
          if (valid.at<float>(y, x) > 0)
            scale_errors->push_back(std::abs(std::log(probabilities.head_width.at<float>(y, x) / image.cols) -
                                             log_scale.at<float>(y, x)));
    }
    if (frames) ++*frames;
  }
  return overlap;
}

namespace {

// The network's layout: the options', or the init model's with --architecture-from-init.
SegmenterConfig ConfigFor(const TrainSegmenterOptions& options) {
  SegmenterConfig config;
  config.width = options.width;
  config.input_width = options.input_width;
  config.input_height = options.input_height;
  config.scale_output = options.scale;
  if (options.architecture_from_init && !options.init.empty()) {
    config = LoadPersonSegmenter(options.init)->config;
    config.scale_output = config.scale_output || options.scale;
  }
  return config;
}

// The frames of the mapping recording of `map`, labelled by the map's mover masks.
std::vector<Frame> FramesOfMap(const fs::path& map, const cv::Size& size, const TrainSegmenterOptions& options) {
  // The map's mover masks label the mapping recording's frames; its sensor depth,
  // when it has some, labels the head widths metrically.
  const fs::path manifest = map / "manifest.json";
  if (!fs::is_regular_file(manifest)) throw InputError(manifest.string(), 0, "not a map bundle (--input-map)");
  nlohmann::json info;
  try {
    info = nlohmann::json::parse(ReadTextFile(manifest));
  } catch (const nlohmann::json::exception& e) {
    throw InputError(manifest.string(), 0, std::string("invalid JSON: ") + e.what());
  }
  if (!info.contains("input") || !info["input"].is_string())
    throw InputError(manifest.string(), 0, "the map does not name its mapping recording (\"input\")");
  const fs::path recording = info["input"].get<std::string>();
  if (!fs::is_directory(recording))
    throw InputError(manifest.string(), 0, "the map's mapping recording " + recording.string() + " is not there");
  if (!fs::is_directory(map / "masks"))
    throw InputError(map.string(), 0, "the map has no mover masks (built with --keep-transients, or without depth)");
  const bool has_depth = ReadKapture(recording).HasDepth();
  return LoadFrames(recording, map, size, options.scale && has_depth ? recording : fs::path(), options.label_head_width,
                    /*missing_mask_is_empty=*/true);
}

// Every training frame: the --input recordings' (their own masks), then the maps'.
std::vector<Frame> LoadTrainingFrames(const TrainSegmenterOptions& options, const cv::Size& size) {
  std::vector<Frame> frames;
  for (size_t i = 0; i < options.inputs.size(); ++i) {
    const fs::path& input = options.inputs[i];
    std::vector<Frame> more = LoadFrames(input, input, size, options.scale_depth.empty() ? fs::path() : options.scale_depth[i],
                                         options.label_head_width);
    frames.insert(frames.end(), std::make_move_iterator(more.begin()), std::make_move_iterator(more.end()));
  }
  for (const fs::path& map : options.maps) {
    std::vector<Frame> more = FramesOfMap(map, size, options);
    frames.insert(frames.end(), std::make_move_iterator(more.begin()), std::make_move_iterator(more.end()));
  }
  if (frames.empty()) throw InputError("train-segmenter: no frames (give --input or --input-map)");
  return frames;
}

// A fresh network of `config`, or the init model's weights in it.
PersonSegmenterNet InitialNet(const SegmenterConfig& config, const TrainSegmenterOptions& options) {
  PersonSegmenterNet net(config);
  if (!options.init.empty()) {
    PersonSegmenterNet init = LoadPersonSegmenter(options.init);
    SegmenterConfig init_config = init->config;
    init_config.scale_output = config.scale_output || init_config.scale_output;
    if (init_config.ToJson() != config.ToJson())
      throw InputError(options.init.string(), 0, "--init model has another architecture than the options ask for");
    if (options.keep_init_share > 0 && init->config.ToJson() != config.ToJson())  // before hours of training
      throw InputError(options.init.string(), 0, "--keep-init needs an init model with the same outputs as the trained one");
    CopySegmenterWeights(init, net);
  }
  return net;
}

// One batch's losses: person BCE + Dice, boundary BCE + Dice, the head-width L1.
struct StepLosses {
  torch::Tensor loss, bce, dice, boundary_bce, scale_l1;
  torch::Tensor probability, target;  // for the batch's IoU
};
StepLosses BatchLosses(PersonSegmenterNet& net, const torch::Tensor& rgb, const torch::Tensor& both,
                       const SegmenterConfig& config, const TrainSegmenterOptions& options) {
  const torch::Tensor output = net->forward(rgb);
  const torch::Tensor logits = output.narrow(1, 0, 2);
  const torch::Tensor probability = torch::sigmoid(logits);
  // Channel 0 person, channel 1 boundary (a few % of the pixels: weighted more).
  const torch::Tensor target = both.select(1, 0), boundary = both.select(1, 1);
  namespace F = torch::nn::functional;
  const torch::Tensor bce = F::binary_cross_entropy_with_logits(
      logits.select(1, 0), target,
      F::BinaryCrossEntropyWithLogitsFuncOptions().weight(1 + (options.positive_weight - 1) * target));
  const torch::Tensor boundary_bce = F::binary_cross_entropy_with_logits(
      logits.select(1, 1), boundary, F::BinaryCrossEntropyWithLogitsFuncOptions().weight(1 + 4 * boundary));
  const torch::Tensor dice = DiceLoss(probability.select(1, 0), target);
  torch::Tensor loss = bce + dice + boundary_bce + 0.5 * DiceLoss(probability.select(1, 1), boundary);
  torch::Tensor scale_l1 = torch::zeros({});
  if (config.scale_output) {
    const torch::Tensor valid = both.select(1, 3);
    scale_l1 = ((output.select(1, 2) - both.select(1, 2)).abs() * valid).sum() / valid.sum().clamp_min(1);
    loss = loss + options.scale_weight * scale_l1;
  }
  return {loss, bce, dice, boundary_bce, scale_l1, probability, target};
}

// What the model's JSON records of its training.
nlohmann::json TrainingRecord(const TrainSegmenterOptions& options, const TrainSegmenterReport& report,
                              const SegmenterConfig& config) {
  nlohmann::json extra = {{"training",
                           {{"steps", report.steps},
                            {"frames", report.frames},
                            {"batch", options.batch},
                            {"crop", {options.crop_width, options.crop_height}},
                            {"learning_rate", options.learning_rate},
                            {"seed", options.seed},
                            {"init", options.init.string()},
                            {"seconds", report.seconds},
                            {"first_loss", report.first_loss},
                            {"last_loss", report.last_loss},
                            {"train_iou", report.train_iou},
                            {"scale_weight", config.scale_output ? options.scale_weight : 0.0}}}};
  extra["person_threshold"] = options.person_threshold;
  std::vector<std::string> inputs;
  for (const auto& p : options.inputs) inputs.push_back(p.string());
  extra["training"]["inputs"] = inputs;
  if (!options.maps.empty()) {
    std::vector<std::string> maps;  // labelled by their mover masks
    for (const auto& p : options.maps) maps.push_back(p.string());
    extra["training"]["maps"] = maps;
  }
  if (!options.scale_depth.empty()) {
    std::vector<std::string> scale_depth;
    for (const auto& p : options.scale_depth) scale_depth.push_back(p.string());
    extra["training"]["scale_depth"] = scale_depth;  // metric scale labels
  }
  return extra;
}

// The saved model's scores on the validation frames.
void Validate(const TrainSegmenterOptions& options, TrainSegmenterReport* report_out) {
  TrainSegmenterReport& report = *report_out;
  PersonSegmenterOptions load;
  load.model_path = options.out.string();
  const auto segmenter = PersonSegmenter::Load(load);
  std::vector<float> scale_errors;
  for (size_t i = 0; i < options.val_images.size(); ++i) {
    const MaskOverlap o =
        ScoreSegmenter(*segmenter, options.val_images[i], options.val_masks[i], &report.val_frames, &scale_errors);
    report.val.intersection += o.intersection;
    report.val.predicted += o.predicted;
    report.val.truth += o.truth;
  }
  if (!scale_errors.empty()) {
    std::nth_element(scale_errors.begin(), scale_errors.begin() + scale_errors.size() / 2, scale_errors.end());
    report.val_scale_error = scale_errors[scale_errors.size() / 2];
  }
}

}  // namespace

TrainSegmenterReport TrainSegmenter(const TrainSegmenterOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("train-segmenter: " + why);
  if (options.threads > 0) torch::set_num_threads(options.threads);
  torch::manual_seed(options.seed);
  std::mt19937_64 rng(options.seed);
  cv::theRNG().state = options.seed;  // the noise augmentation draws from OpenCV's generator
  const auto start = std::chrono::steady_clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(); };

  const SegmenterConfig config = ConfigFor(options);
  const cv::Size size(config.input_width, config.input_height), crop(options.crop_width, options.crop_height);
  if (crop.width > size.width || crop.height > size.height)
    throw InputError(options.init.string(), 0,
                     fmt::format("the crop {}x{} does not fit the model's input {}x{}", crop.width, crop.height,
                                 size.width, size.height));
  const std::vector<Frame> frames = LoadTrainingFrames(options, size);

  PersonSegmenterNet net = InitialNet(config, options);
  net->train();
  ToChannelsLast(*net);  // twice as fast a step (1.2 -> 0.65 s, batch 4 at 320x240, 1 thread)
  torch::optim::Adam optimizer(net->parameters(), torch::optim::AdamOptions(options.learning_rate));
  const fs::path log_path = options.log.empty() ? fs::path(options.out.string() + ".loss.csv") : options.log;
  if (log_path.has_parent_path()) fs::create_directories(log_path.parent_path());
  std::ofstream log(log_path);
  if (!log) throw InputError(log_path.string(), 0, "cannot write the loss log");
  log << "step,loss,bce,dice,boundary_bce,scale_l1,iou,lr,seconds\n";

  TrainSegmenterReport report;
  report.frames = static_cast<int64_t>(frames.size());
  std::deque<double> losses, ious;
  double first_sum = 0;
  const int64_t window = std::min<int64_t>(50, options.steps);
  ProgressBar progress("train-segmenter", static_cast<size_t>(options.steps));
  for (int64_t step = 0; step < options.steps; ++step) {
    if (options.time_limit_s > 0 && elapsed() > options.time_limit_s) break;
    double lr = options.learning_rate;
    if (step >= options.steps * 0.6) lr *= 0.3;
    if (step >= options.steps * 0.85) lr *= 0.3;
    for (auto& group : optimizer.param_groups())
      static_cast<torch::optim::AdamOptions&>(group.options()).lr(lr);

    std::vector<torch::Tensor> rgbs, targets;
    std::uniform_int_distribution<size_t> pick(0, frames.size() - 1);
    for (int b = 0; b < options.batch; ++b) {
      cv::Mat rgb, target;
      Augment(frames[pick(rng)], crop, options.max_zoom, options.zoom_share, rng, &rgb, &target);
      rgbs.push_back(TensorFromMat(rgb));
      targets.push_back(TensorFromMat(target));
    }
    const torch::Tensor rgb = ChannelsLastInput(torch::cat(rgbs, 0)), both = torch::cat(targets, 0);
    const StepLosses step_losses = BatchLosses(net, rgb, both, config, options);
    const torch::Tensor &loss = step_losses.loss, &probability = step_losses.probability, &target = step_losses.target;
    optimizer.zero_grad();
    loss.backward();
    optimizer.step();

    const double loss_value = loss.item<double>();
    const auto predicted = probability.detach().select(1, 0) > 0.5, truth = target > 0.5;
    const double inter = (predicted & truth).sum().item<double>(), uni = (predicted | truth).sum().item<double>();
    const double iou = uni > 0 ? inter / uni : 1.0;
    if (step < window) first_sum += loss_value;
    losses.push_back(loss_value);
    ious.push_back(iou);
    if (static_cast<int64_t>(losses.size()) > window) {
      losses.pop_front();
      ious.pop_front();
    }
    log << fmt::format("{},{:.5f},{:.5f},{:.5f},{:.5f},{:.5f},{:.4f},{:.2e},{:.1f}\n", step + 1, loss_value,
                       step_losses.bce.item<double>(), step_losses.dice.item<double>(),
                       step_losses.boundary_bce.item<double>(), step_losses.scale_l1.item<double>(), iou, lr,
                       elapsed());
    report.steps = step + 1;
    if (report.steps % 10 == 0) log.flush();  // the log is how a long run is followed
    progress.Tick();
  }
  progress.Finish();
  log.flush();
  if (report.steps == 0) throw InputError("train-segmenter: the time limit ended training before its first step");
  report.first_loss = first_sum / std::min<int64_t>(window, report.steps);
  for (double l : losses) report.last_loss += l / losses.size();
  for (double i : ious) report.train_iou += i / ious.size();
  report.seconds = elapsed();

  net->eval();
  ToDefaultLayout(*net);
  if (!options.init.empty() && options.keep_init_share > 0) BlendTowardsInit(options.init, options.keep_init_share, net);
  SavePersonSegmenter(net, options.out, TrainingRecord(options, report, config));

  Validate(options, &report);
  return report;
}

}  // namespace dnd
