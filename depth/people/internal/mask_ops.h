#pragma once
// Mask helpers that the people code shares (occluder filter, second opinion,
// ground contact).
#include <opencv2/core.hpp>

namespace dnd {

// The pixels within `radius` of a non-zero one of `binary` (CV_8U), by a disc;
// `binary` itself for radius <= 0.
cv::Mat DilateDisc(const cv::Mat& binary, int radius);

// Throws InputError unless `mask` is CV_16U or CV_8U of `size`; `what` names it.
void CheckMask(const cv::Mat& mask, const cv::Size& size, const char* what);
// CV_8U 255 where `mask` (CV_16U or CV_8U, may be empty) is non-zero.
cv::Mat ToBinary(const cv::Mat& mask, const cv::Size& size);
// CV_16U instances: a CV_16U mask as it is (copied), a CV_8U one split into
// 8-connected components, an empty one all 0.
cv::Mat ToInstances(const cv::Mat& mask, const cv::Size& size);
// CV_32S labels: a CV_16U mask's values, a CV_8U mask's 8-connected components.
// Throws InputError for another type.
cv::Mat InstanceLabels(const cv::Mat& mask);

}  // namespace dnd
