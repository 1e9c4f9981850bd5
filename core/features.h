#pragma once
// Local features shared by mapping (database images) and localisation (queries):
// OpenCV SIFT with RootSIFT normalisation (Arandjelovic & Zisserman, CVPR 2012),
// stored as uint8 (RootSIFT * 512, clamped) so that the map bundle stays compact.
// The same function must run on map and query images.
#include <opencv2/core.hpp>
#include <vector>

namespace dnd {

struct FeatureOptions {
  int max_features = 2000;        // strongest keypoints kept (0 = all)
  double contrast_threshold = 0.02;  // OpenCV SIFT contrast threshold (lower = more)
  double edge_threshold = 10.0;
  int octave_layers = 3;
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
