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
  // (125 at 320x240, where the synthetic venue's queries have 280-800 and stay as
  // they were). 500: soft TUM keyframes 39 -> 500 keypoints per query, 8/10 -> 10/10
  // registered; 1000 gave the same poses at 1.5-2x the extraction time. Off by
  // default (dnd map --target-features 500 turns it on for a map and its queries):
  // on tiny seed 7 it moved four queries of the weakest run 0.15-0.36 m off (recall
  // 0.933 -> 0.733), and TUM fr1 dev lost one query's rotation; not understood yet.
  int target_features = 0;
  // The floor of the lowered threshold (OpenCV units: the DoG contrast in [0, 1]
  // grey, times octave_layers). 0.001 is 1/20 of the default threshold: a keyframe
  // whose contrast is scaled by 0.15 and blurred by 2.5 px still gives its scene's
  // structure there, while JPEG noise is below it.
  double min_contrast_threshold = 0.001;
  bool Check(std::string* why) const;
};

// What the extractor did for one image (adaptive detection), for logs and tests.
struct FeatureReport {
  int first_octave = 0;             // octave of the keypoints returned
  double contrast_threshold = 0.0;  // threshold that gave them (the lowest kept response when lowered)
  int passes = 1;                   // SIFT detections run (1 = none lowered, at most 3)
  int nominal_count = 0;            // keypoints at contrast_threshold and the size's octave
};

struct Features {
  std::vector<cv::KeyPoint> keypoints;  // OpenCV pixel convention
  cv::Mat descriptors;                  // N x 128 CV_8U RootSIFT
  // Float copy (N x 128 CV_32F, L2-normalised) for matching; built from `descriptors`.
  cv::Mat DescriptorsFloat() const;
};

// Extracts RootSIFT from an 8-bit BGR or grey image. `mask` (optional, CV_8U,
// non-zero = allowed) restricts detection.
// Adaptive detection (FeatureOptions::target_features) runs SIFT up to three times
// on an image short of the target; `report` (optional) says what was done.
// Throws InputError for an empty image, invalid options or a mask of another size.
Features ExtractRootSift(const cv::Mat& image, const FeatureOptions& options = {},
                         const cv::Mat& mask = cv::Mat(), FeatureReport* report = nullptr);

}  // namespace dnd
