#pragma once
// An optional person detector (OpenCV DNN over a Darknet model) whose boxes become
// occluder masks. Made for Yolo-Fastest 1.1 "body" (one class: person); any
// Darknet YOLO with a person class at index `person_class` works. The model is
// given by the user (a folder with one .cfg and one .weights); dnd works without it.
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace dnd {

struct PersonDetectorOptions {
  std::string model_dir;         // folder holding <name>.cfg and <name>.weights
  int input_size = 320;          // network input, pixels (square; multiple of 32)
  double min_confidence = 0.5;   // objectness x class score
  double nms_threshold = 0.4;    // IoU for non-maximum suppression
  int person_class = 0;
  bool Check(std::string* why) const;
};

struct PersonBox {
  cv::Rect2d box;     // pixels, clipped to the image
  double confidence = 0;
};

class PersonDetector {
 public:
  // Loads the model; throws InputError naming the folder or file when it is
  // missing or OpenCV cannot read it.
  explicit PersonDetector(const PersonDetectorOptions& options);
  ~PersonDetector();
  // `image`: CV_8UC3 BGR. Boxes sorted by confidence (highest first). Safe to call
  // from several threads (calls are serialised: one network).
  std::vector<PersonBox> Detect(const cv::Mat& image);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  PersonDetectorOptions options_;
  std::mutex mutex_;
};

// Instance mask (CV_16U, box k -> value k+1) from boxes. Where boxes overlap, the
// box whose bottom edge is lower in the image wins: on a floor, that person is
// nearer and occludes the other.
cv::Mat BoxesToInstanceMask(const std::vector<PersonBox>& boxes, const cv::Size& size);

}  // namespace dnd
