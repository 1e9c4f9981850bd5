#pragma once
// Local features shared by mapping (database images) and localisation (queries):
// OpenCV SIFT with RootSIFT normalisation (Arandjelovic & Zisserman, CVPR 2012),
// stored as uint8 (RootSIFT * 512, clamped) so that the map bundle stays compact.
// The same function must run on map and query images.
#include <opencv2/core.hpp>
#include <algorithm>
#include <string>
#include <vector>

namespace dnd {

struct FeatureOptions {
  int max_features = 2000;        // strongest keypoints kept (0 = all)
  double contrast_threshold = 0.02;  // OpenCV SIFT contrast threshold (lower = more)
  double edge_threshold = 10.0;
  int octave_layers = 3;
  // The scale space's first octave, as in Lowe (IJCV 2004) and VLFeat / COLMAP:
  // -1 doubles the image first (OpenCV's only mode; finer keypoints, ~4x the
  // pyramid's pixels), 0 starts at the image's own resolution. OpenCV 4.6 always
  // doubles its input, so 0 runs it on the image downsampled 2x (area filter: the
  // doubled half image is the full one up to the content above half its Nyquist
  // frequency, which the base blur of 1.6 px removes to < 5 % anyway) and scales the
  // keypoints back. Map and queries need not share it (SIFT is scale invariant; the
  // doubled octave only adds finer keypoints): maps are built with -1
  // (MapBuildOptions::features, every point for the dense prior), queries with 0
  // (LocalizerOptions::features, the default here). A map bundle records its value
  // (info.options.features.first_octave; bundles without it were made with -1).
  int first_octave = 0;
  // Images whose longer side is below this many pixels start at octave -1 whatever
  // first_octave says (0 = never): at 320x240 the keypoints of octaves >= 0 are too
  // few for an accurate pose (synthetic tiny seeds 1 / 5 / 7 / 11, recall at 0.1 m,
  // 1 deg: 0.80 / 0.47 / 0.67 / 0.67 against 1.0 / 0.93 / 0.93 / 0.93 doubled), at
  // 640x480 they are not (TUM: 24/24, 1.4 cm / 0.55 deg). Recorded with it.
  int double_below_long_side = 640;
  // The first octave an image of this size gets.
  int FirstOctaveFor(const cv::Size& size) const {
    return std::max(size.width, size.height) < double_below_long_side ? -1 : first_octave;
  }

  // Adaptive detection (off when target_features is 0). An image that gives fewer
  // than target_features keypoints at contrast_threshold (a soft, low-contrast or
  // plain one: a blurred real keyframe gives 15-90 at 640x480) is detected again with
  // the threshold lowered as far as it takes to reach target_features, but not below
  // min_contrast_threshold: the strongest target_features extrema at a threshold the
  // first count predicts (at the floor when that falls short). Images that reach the
  // target at contrast_threshold cost nothing more. The first octave stays as
  // FirstOctaveFor says: the doubled octave on soft 640x480 queries gave no
  // accuracy at 7x the time (docs/localize.md#adaptive-features). A map and its
  // queries share these values (the map bundle records them, RecordedFeatureOptions
  // reads them back for the localiser). A max_features below it bounds it.
  // Keypoints for a 640x480 image; other sizes get it scaled by their pixel count
  // (125 at 320x240 for 500). Off for every image by default: on for all of them
  // (1000), tiny seeds 1-8 lost two queries (116/120 registered, recall 0.933 ->
  // 0.908: plain map images of seeds 2 and 7 lowered), Bonn one at (0.1 m, 1 deg) and
  // TUM fr1 0.1 cm of median, at a second SIFT pass on every real 640x480 query
  // (docs/localize.md#adaptive-features). Low-contrast images get soft_target_features.
  int target_features = 0;
  // The target for an image of low contrast (grey levels spread below
  // full_contrast_spread: a soft keyframe), whatever target_features says (the larger
  // of the two applies). 1000 (issue 19): soft TUM keyframes, 14-87 keypoints per
  // image at the fixed threshold, get 1000 per map image and 443-1000 per query (the
  // blurred image has no more extrema at octave 0); images of normal contrast (every
  // frame of TUM fr1, Bonn and the synthetic venues) are not touched. 0 = off.
  int soft_target_features = 1000;
  // A low-contrast image (spread below full_contrast_spread) that FirstOctaveFor puts
  // at octave 0 and that is still short of its target at the threshold's floor is
  // detected once more at the doubled octave, at the floor, and keeps that when it
  // gives more (issue 19: "an upsampled first octave where images are soft"): blurred
  // 640x480 keyframes have too few scale-space extrema at octave 0 (443 / 612 / 1000
  // keypoints per soft TUM query, min / median / max). The choice is the
  // extractor's, per image, like FirstOctaveFor's (FeatureReport::first_octave says
  // which); images of normal contrast (every frame of TUM fr1, Bonn and the
  // synthetic venues) are not touched (docs/localize.md#adaptive-features).
  bool double_soft_images = true;
  // The floor of the lowered threshold (OpenCV units: the DoG contrast in [0, 1]
  // grey, times octave_layers), for an image of full contrast (see
  // full_contrast_spread). 0.001 is 1/20 of the default threshold: JPEG noise is
  // below it.
  double min_contrast_threshold = 0.001;
  // SIFT's thresholds are absolute in grey levels, so a low-contrast image (a soft
  // keyframe: its contrast scaled by 0.15) loses most of its keypoints, and the
  // floor binds before the target is reached. An image whose grey levels spread
  // (1st to 99th percentile, as a share of the 8-bit range) less than this has both
  // thresholds (contrast_threshold, min_contrast_threshold) scaled by spread /
  // full_contrast_spread (at most 1/20 of them): the same as stretching its contrast
  // to this spread, which leaves the descriptors (normalised) as they are. 0.4 is
  // below every image of TUM fr1 (>= 0.82), Bonn (>= 0.74) and the synthetic venues
  // (>= 0.45), which stay as they were; soft TUM keyframes spread 0.13-0.15. 0 =
  // absolute thresholds (maps built before this option; RecordedFeatureOptions).
  double full_contrast_spread = 0.4;
  // The factor FeatureOptions' thresholds get for an image whose grey levels spread
  // `spread` (see full_contrast_spread): 1 when off or at full contrast.
  double ContrastScale(double spread) const;
  // The keypoint target of an image of `size` whose grey levels spread `spread`:
  // target_features, or soft_target_features below full_contrast_spread, scaled by
  // the pixel count and bounded by max_features; 0 = no adaptive detection.
  int TargetFor(const cv::Size& size, double spread) const;
  bool Check(std::string* why) const;
};

// What the extractor did for one image (adaptive detection), for logs and tests.
struct FeatureReport {
  int first_octave = 0;             // octave of the keypoints returned
  double contrast_threshold = 0.0;  // threshold that gave them (the lowest kept response when lowered)
  int passes = 1;                   // SIFT detections run (1 = none lowered, at most 3)
  int nominal_count = 0;            // keypoints at contrast_threshold and the size's octave
  double grey_spread = 1.0;         // 1st to 99th percentile of the grey levels, share of 255
  double contrast_scale = 1.0;      // factor on both thresholds (FeatureOptions::ContrastScale)
};

struct Features {
  std::vector<cv::KeyPoint> keypoints;  // OpenCV pixel convention
  cv::Mat descriptors;                  // N x 128 CV_8U RootSIFT
  // Float copy (N x 128 CV_32F, L2-normalised) for matching; built from `descriptors`.
  cv::Mat DescriptorsFloat() const;
};

// Extracts RootSIFT from an 8-bit BGR or grey image. `mask` (optional, CV_8U,
// non-zero = allowed) restricts detection: max_features (and the adaptive target)
// count only the keypoints it allows.
// Adaptive detection (FeatureOptions::target_features) runs SIFT up to three times
// on an image short of the target, with thresholds relative to a low-contrast image's
// spread (FeatureOptions::full_contrast_spread); `report` (optional) says what was done.
// Throws InputError for an empty image, invalid options or a mask of another size.
Features ExtractRootSift(const cv::Mat& image, const FeatureOptions& options = {},
                         const cv::Mat& mask = cv::Mat(), FeatureReport* report = nullptr);

}  // namespace dnd
