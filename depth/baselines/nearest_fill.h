#pragma once
// Nearest-valid fill: the simplest dense baseline. Every pixel takes the depth of
// the closest valid pixel of the sparse prior (Euclidean distance in the image).
#include <opencv2/core.hpp>

namespace dnd {

// `sparse_depth`: CV_32F metres, 0 = empty. Returns CV_32F of the same size where
// every pixel is filled; valid input pixels keep their value. A map without any
// valid pixel comes back all zero (nothing to propagate). Throws InputError on a
// non-CV_32F input.
cv::Mat NearestFill(const cv::Mat& sparse_depth);

}  // namespace dnd
