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
  bool Check(std::string* why) const;
};

struct Features {
  std::vector<cv::KeyPoint> keypoints;  // OpenCV pixel convention
  cv::Mat descriptors;                  // N x 128 CV_8U RootSIFT
  // Float copy (N x 128 CV_32F, L2-normalised) for matching; built from `descriptors`.
  cv::Mat DescriptorsFloat() const;
};

// Extracts RootSIFT from an 8-bit BGR or grey image. `mask` (optional, CV_8U,
// non-zero = allowed) restricts detection.
Features ExtractRootSift(const cv::Mat& image, const FeatureOptions& options = {},
                         const cv::Mat& mask = cv::Mat());

}  // namespace dnd
