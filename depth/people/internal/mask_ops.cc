#include "depth/people/internal/mask_ops.h"

#include <string>

#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace dnd {

cv::Mat DilateDisc(const cv::Mat& binary, int radius) {
  if (radius <= 0) return binary;
  cv::Mat out;
  cv::dilate(binary, out, cv::getStructuringElement(cv::MORPH_ELLIPSE, {2 * radius + 1, 2 * radius + 1}));
  return out;
}

void CheckMask(const cv::Mat& mask, const cv::Size& size, const char* what) {
  if (mask.size() != size || (mask.type() != CV_16UC1 && mask.type() != CV_8UC1))
    throw InputError(std::string(what) + ": the mask must be CV_16U or CV_8U of the image's size");
}

cv::Mat ToBinary(const cv::Mat& mask, const cv::Size& size) {
  if (mask.empty()) return cv::Mat(size, CV_8U, cv::Scalar(0));
  CheckMask(mask, size, "occluder filter");
  return mask > 0;
}

cv::Mat ToInstances(const cv::Mat& mask, const cv::Size& size) {
  if (mask.empty()) return cv::Mat(size, CV_16U, cv::Scalar(0));
  CheckMask(mask, size, "occluder filter");
  if (mask.type() == CV_16UC1) return mask.clone();
  cv::Mat labels, out;
  cv::connectedComponents(ToBinary(mask, size), labels, 8, CV_32S);
  labels.convertTo(out, CV_16U);
  return out;
}

cv::Mat InstanceLabels(const cv::Mat& mask) {
  cv::Mat labels;
  if (mask.type() == CV_16UC1) {
    mask.convertTo(labels, CV_32S);
  } else if (mask.type() == CV_8UC1) {
    cv::connectedComponents(mask > 0, labels, 8, CV_32S);
  } else {
    throw InputError("person_mask must be CV_16UC1 or CV_8UC1");
  }
  return labels;
}

}  // namespace dnd
