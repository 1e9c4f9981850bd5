#pragma once
// How a camera frame becomes the network's fixed-size input, shared by the
// training loader and the inference backend so that both see the same thing.
// OpenCV only (no libtorch).
#include <opencv2/core.hpp>

namespace dnd {

// Resizes a sparse depth map (CV_32F, 0 = none) without inventing values: each
// valid source pixel maps to the target pixel that contains it, the nearest depth
// wins (interpolation would blend foreground and background at every edge).
cv::Mat ResizeSparseDepth(const cv::Mat& depth, const cv::Size& size);

// Nearest-neighbour resize of an instance mask (CV_16U or CV_8U), keeping ids.
cv::Mat ResizeInstanceMask(const cv::Mat& mask, const cv::Size& size);

// BGR CV_8UC3 at any size -> RGB CV_32FC3 in [0,1] at `size` (area interpolation).
cv::Mat NetworkImage(const cv::Mat& bgr, const cv::Size& size);

// Sets prior pixels inside the mask (non-zero) to 0: moving people occlude the map.
void RemovePriorInsideMask(cv::Mat* depth, const cv::Mat& mask);

}  // namespace dnd
