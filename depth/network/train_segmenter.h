#pragma once
// `dnd train-segmenter`: supervised training of the person segmenter
// (depth/people/person_segmenter.h) on the person masks of venue recordings. Public,
// libtorch-free entry point for the CLI.
#include <cstdint>
#include <string>
#include <vector>

#include "core/fs.h"
#include "depth/people/people_options.h"
#include "depth/people/person_segmenter.h"

namespace dnd {

struct TrainSegmenterOptions {
  std::vector<fs::path> inputs;   // kapture folders with images and masks/<image>.png (e.g. DATA/train)
  // Map bundles whose mover masks (the transient test's, MAP/masks/) label their
  // mapping recordings' frames: the venue teaches the segmenter its own people,
  // without hand-made masks. With `scale` and a recording with depth, the head widths
  // are labelled from that depth.
  std::vector<fs::path> maps;
  // Held-out frames, pairwise: a kapture with the images (DATA/query) and one with
  // their masks (DATA/query_gt); scored after training, never trained on.
  std::vector<fs::path> val_images, val_masks;
  fs::path out;                   // M.pt (+ M.json)
  fs::path init;                  // optional: start from this model's weights (same architecture; a model
                                  // without the scale output may start one with it)
  // Take width and input size from `init` instead of the fields below (fine-tuning a
  // shipped model whose architecture the caller does not know).
  bool architecture_from_init = false;
  int width = 16;                 // U-Net channels at full resolution
  int input_width = 320, input_height = 240;  // frames are resized to this, as at inference
  int64_t steps = 1500;
  int batch = 8;
  int crop_width = 192, crop_height = 144;    // random crops (multiples of 16) of the resized frames
  double learning_rate = 2e-3;    // Adam; x0.3 after 60 % and again after 85 % of the steps
  // Zoom augmentation: this share of the crops is magnified first, by a log-uniform
  // factor in [1, max_zoom] (1 = off). Query cameras come nearer to people than a
  // mapping run does (docs/training.md, "Venue segmenter").
  double max_zoom = 1.0;
  double zoom_share = 0.5;
  // The decision threshold the model is to be used at, written into its JSON
  // ("person_threshold"; PersonSegmenterOptions::threshold 0 reads it).
  double person_threshold = kDefaultPersonThreshold;
  // After training, the weights are mixed back towards `init`'s by this share
  // (0 = the fine-tuned weights as they are; docs/training.md, "Venue segmenter").
  double keep_init_share = 0.0;
  double positive_weight = 2.0;   // BCE weight of person pixels (they are ~20 % of a crowded frame)
  bool scale = false;             // also learn the head-width output (SegmenterConfig::scale_output)
  double scale_weight = 1.0;      // weight of its L1 loss on log head width
  // Optional, one per input (or none): kapture folders with GT depth records for the
  // inputs' images (DATA/train_gt from dnd synth --train-depth). Their frames take
  // metric scale labels (MetricScaleLabels) instead of the heads measured in the
  // masks: near people, whose heads the top border cuts, get labels too.
  std::vector<fs::path> scale_depth;
  // Metres: the width the ground-contact painting inverts the labels with.
  double label_head_width = PersonHeadOptions{}.width_m;
  double time_limit_s = 0;        // stop early and save after this much wall time; 0 = none
  int threads = 0;                // libtorch intra-op threads (0 = default)
  uint64_t seed = 1;
  fs::path log;                   // loss log CSV (empty = <out>.loss.csv)
  bool Check(std::string* why) const;
};

struct TrainSegmenterReport {
  int64_t steps = 0, frames = 0;
  double seconds = 0;
  double first_loss = 0, last_loss = 0;  // means of the first / last min(50, steps) steps
  double train_iou = 0;                  // over the last min(50, steps) batches, threshold 0.5
  MaskOverlap val;                       // all held-out frames, through PersonSegmenter::Instances
  int64_t val_frames = 0;
  // Scale output, held-out: median |log(predicted / labelled head width)| over the
  // pixels of people whose heads are whole (-1 without a scale output).
  double val_scale_error = -1;
  std::string Summary() const;
};

// Trains and writes options.out (+ .json) atomically. Throws InputError on bad
// input (a folder without images, a frame without its mask, bad options).
TrainSegmenterReport TrainSegmenter(const TrainSegmenterOptions& options);

// The scale output's labels from an instance mask (CV_16U, 0 = background), at its
// resolution: CV_32F log(head width / image width) and CV_32F 1/0 validity, valid on
// every pixel of a person whose head is whole in the image (train_segmenter.cc says
// what counts as whole). Exposed for its tests.
void HeadScaleLabels(const cv::Mat& instances, cv::Mat* log_scale, cv::Mat* valid);

// Metric scale labels: every person pixel with depth z > 0 gets log(fx * head_width /
// z / image width), the head width in pixels a head at that depth would have. Same
// layout as HeadScaleLabels; `depth` is CV_32F at the mask's size.
void MetricScaleLabels(const cv::Mat& instances, const cv::Mat& depth, double fx, double head_width,
                       cv::Mat* log_scale, cv::Mat* valid);

// Scores a segmenter on frames whose masks are known: images from `images_root`,
// masks from `masks_root`/masks/<image>.png. Throws InputError when a mask is missing.
// `scale_errors` (optional) collects |log(predicted / labelled head width)| per
// labelled person pixel when the segmenter has a scale output.
MaskOverlap ScoreSegmenter(const PersonSegmenter& segmenter, const fs::path& images_root, const fs::path& masks_root,
                           int64_t* frames = nullptr, std::vector<float>* scale_errors = nullptr);

}  // namespace dnd
