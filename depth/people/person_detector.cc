#include "depth/people/person_detector.h"

#include <algorithm>
#include <numeric>

#include <opencv2/dnn.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/fs.h"

namespace dnd {

bool PersonDetectorOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (model_dir.empty()) return fail("the detector needs a model folder");
  if (input_size < 32 || input_size % 32 != 0) return fail("input_size must be a positive multiple of 32");
  if (!(min_confidence > 0 && min_confidence < 1)) return fail("min_confidence must be in (0, 1)");
  if (!(nms_threshold > 0 && nms_threshold <= 1)) return fail("nms_threshold must be in (0, 1]");
  if (person_class < 0) return fail("person_class must be >= 0");
  return true;
}

struct PersonDetector::Impl {
  cv::dnn::Net net;
  std::vector<std::string> outputs;
};

namespace {

fs::path FindOne(const fs::path& dir, const std::string& extension) {
  fs::path found;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.path().extension() != extension) continue;
    if (!found.empty()) throw InputError(dir.string(), 0, "more than one " + extension + " file in the detector folder");
    found = entry.path();
  }
  if (found.empty()) throw InputError(dir.string(), 0, "no " + extension + " file in the detector folder");
  return found;
}

}  // namespace

PersonDetector::PersonDetector(const PersonDetectorOptions& options) : options_(options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("PersonDetectorOptions: " + why);
  const fs::path dir = options.model_dir;
  if (!fs::is_directory(dir)) throw InputError(dir.string(), 0, "detector folder not found");
  const fs::path cfg = FindOne(dir, ".cfg"), weights = FindOne(dir, ".weights");
  impl_ = std::make_unique<Impl>();
  try {
    impl_->net = cv::dnn::readNetFromDarknet(cfg.string(), weights.string());
  } catch (const cv::Exception& e) {
    throw InputError(cfg.string(), 0, std::string("cannot load the Darknet model: ") + e.what());
  }
  if (impl_->net.empty()) throw InputError(cfg.string(), 0, "cannot load the Darknet model");
  impl_->net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  impl_->net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
  impl_->outputs = impl_->net.getUnconnectedOutLayersNames();
}

PersonDetector::~PersonDetector() = default;

std::vector<PersonBox> PersonDetector::Detect(const cv::Mat& image) {
  if (image.empty() || image.type() != CV_8UC3) throw InputError("PersonDetector: image must be CV_8UC3");
  const cv::Mat blob = cv::dnn::blobFromImage(image, 1.0 / 255.0, cv::Size(options_.input_size, options_.input_size),
                                              cv::Scalar(), /*swapRB=*/true, /*crop=*/false);
  std::vector<cv::Mat> outs;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    impl_->net.setInput(blob);
    impl_->net.forward(outs, impl_->outputs);
  }
  // YOLO region rows: cx, cy, w, h (fractions of the image), objectness, class scores.
  std::vector<cv::Rect> rects;
  std::vector<float> scores;
  const double w = image.cols, h = image.rows;
  for (const cv::Mat& out : outs) {
    for (int i = 0; i < out.rows; ++i) {
      const float* row = out.ptr<float>(i);
      if (out.cols <= 5 + options_.person_class) continue;
      const float score = row[5 + options_.person_class];
      if (score < options_.min_confidence) continue;
      const double bw = row[2] * w, bh = row[3] * h;
      const double x0 = row[0] * w - bw / 2, y0 = row[1] * h - bh / 2;
      rects.emplace_back(cv::Rect(cvRound(x0), cvRound(y0), cvRound(bw), cvRound(bh)));
      scores.push_back(score);
    }
  }
  std::vector<int> keep;
  cv::dnn::NMSBoxes(rects, scores, static_cast<float>(options_.min_confidence),
                    static_cast<float>(options_.nms_threshold), keep);
  std::vector<PersonBox> boxes;
  const cv::Rect2d frame(0, 0, w, h);
  for (int k : keep) {
    const cv::Rect2d box = cv::Rect2d(rects[k]) & frame;
    if (box.area() <= 0) continue;
    boxes.push_back({box, scores[k]});
  }
  std::sort(boxes.begin(), boxes.end(), [](const PersonBox& a, const PersonBox& b) { return a.confidence > b.confidence; });
  return boxes;
}

cv::Mat BoxesToInstanceMask(const std::vector<PersonBox>& boxes, const cv::Size& size) {
  cv::Mat mask(size, CV_16U, cv::Scalar(0));
  std::vector<int> order(boxes.size());
  std::iota(order.begin(), order.end(), 0);
  // Paint far (higher bottom edge) first, so nearer people overwrite them.
  std::sort(order.begin(), order.end(),
            [&](int a, int b) { return boxes[a].box.br().y < boxes[b].box.br().y; });
  const cv::Rect frame(0, 0, size.width, size.height);
  for (int k : order) {
    const cv::Rect2d& b = boxes[k].box;
    const cv::Rect r = cv::Rect(cv::Point(cvFloor(b.x), cvFloor(b.y)), cv::Point(cvCeil(b.br().x), cvCeil(b.br().y))) & frame;
    if (r.area() > 0) mask(r).setTo(k + 1);
  }
  return mask;
}

}  // namespace dnd
