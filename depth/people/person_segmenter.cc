#include "depth/people/person_segmenter.h"

#include <algorithm>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace dnd {

bool PersonSegmenterOptions::Check(std::string* why) const {
  if (!(threshold == 0 || (threshold > 0 && threshold < 1))) {
    if (why) *why = "segmenter threshold must be in (0, 1), or 0 for the model's own";
    return false;
  }
  if (!(seed_threshold > 0 && seed_threshold < 1)) {
    if (why) *why = "segmenter seed_threshold must be in (0, 1)";
    return false;
  }
  if (!(boundary_threshold > 0 && boundary_threshold < 1)) {
    if (why) *why = "segmenter boundary_threshold must be in (0, 1)";
    return false;
  }
  if (!(min_blob_area >= 0 && min_blob_area <= 1)) {
    if (why) *why = "segmenter min_blob_area must be in [0, 1] of the image";
    return false;
  }
  if (grow_pixels < 0 || grow_pixels > 16) {
    if (why) *why = "segmenter grow_pixels must be in [0, 16]";
    return false;
  }
  return true;
}

namespace {

// The 8-connected regions of `mask` that hold at least one pixel of `seeds`
// (hysteresis, as Canny's edges: a weak response counts where it continues a strong one).
cv::Mat KeepSeededRegions(const cv::Mat& mask, const cv::Mat& seeds) {
  cv::Mat labels;
  const int n = cv::connectedComponents(mask, labels, 8, CV_32S);
  std::vector<uint8_t> seeded(n, 0);
  for (int i = 0; i < mask.rows * mask.cols; ++i)
    if (seeds.at<uint8_t>(i)) seeded[labels.at<int32_t>(i)] = 1;
  cv::Mat kept = cv::Mat::zeros(mask.size(), CV_8UC1);
  for (int i = 0; i < mask.rows * mask.cols; ++i)
    if (labels.at<int32_t>(i) > 0 && seeded[labels.at<int32_t>(i)]) kept.at<uint8_t>(i) = 255;
  return kept;
}

}  // namespace

cv::Mat InstancesFromProbabilities(const PersonProbabilities& probabilities, const PersonSegmenterOptions& options) {
  const cv::Mat& person_p = probabilities.person;
  if (person_p.empty() || person_p.type() != CV_32F) throw InputError("person probabilities must be CV_32F");
  const bool has_boundary = !probabilities.boundary.empty();
  if (has_boundary && (probabilities.boundary.type() != CV_32F || probabilities.boundary.size() != person_p.size()))
    throw InputError("boundary probabilities must be CV_32F of the person probabilities' size");
  const double threshold = options.threshold > 0 ? options.threshold : kDefaultPersonThreshold;
  cv::Mat person = person_p > threshold;
  if (options.seed_threshold > threshold) person = KeepSeededRegions(person, person_p > options.seed_threshold);
  cv::Mat core = person.clone();
  if (has_boundary) core.setTo(0, probabilities.boundary > options.boundary_threshold);
  cv::Mat labels;
  int n = cv::connectedComponents(core, labels, 4, CV_32S);
  // Flood the cores' labels into the rest of the person mask, breadth first (so a
  // boundary pixel joins the nearer core).
  const int w = person.cols, h = person.rows;
  std::vector<int> queue;
  queue.reserve(static_cast<size_t>(w) * h);
  for (int i = 0; i < w * h; ++i)
    if (labels.at<int32_t>(i) > 0) queue.push_back(i);
  for (size_t head = 0; head < queue.size(); ++head) {
    const int i = queue[head], x = i % w, y = i / w;
    const int label = labels.at<int32_t>(i);
    const int neighbours[4][2] = {{x - 1, y}, {x + 1, y}, {x, y - 1}, {x, y + 1}};
    for (const auto& [nx, ny] : neighbours) {
      if (nx < 0 || ny < 0 || nx >= w || ny >= h) continue;
      const int j = ny * w + nx;
      if (!person.at<uint8_t>(j) || labels.at<int32_t>(j) != 0) continue;
      labels.at<int32_t>(j) = label;
      queue.push_back(j);
    }
  }
  // Person pixels no core reached: their own blobs.
  cv::Mat rest = person & (labels == 0), rest_labels;
  const int m = cv::connectedComponents(rest, rest_labels, 8, CV_32S);
  for (int i = 0; i < w * h; ++i)
    if (rest_labels.at<int32_t>(i) > 0) labels.at<int32_t>(i) = n - 1 + rest_labels.at<int32_t>(i);
  n += m - 1;
  std::vector<int> area(n, 0);
  for (int i = 0; i < w * h; ++i) ++area[labels.at<int32_t>(i)];
  std::vector<uint16_t> id_of(n, 0);
  uint16_t next = 0;
  const int min_blob_pixels = std::max(1, PixelsOfArea(options.min_blob_area, person.size()));
  for (int i = 1; i < n && next < 65535; ++i)
    if (area[i] >= min_blob_pixels) id_of[i] = ++next;
  cv::Mat instances(person.size(), CV_16U);
  for (int i = 0; i < w * h; ++i) instances.at<uint16_t>(i) = id_of[labels.at<int32_t>(i)];
  // Each instance grows into the background next to it, one pixel a step (where two
  // compete, the higher id takes the pixel).
  for (int g = 0; g < options.grow_pixels; ++g) {
    cv::Mat grown;
    cv::dilate(instances, grown, cv::getStructuringElement(cv::MORPH_RECT, {3, 3}));
    grown.copyTo(instances, instances == 0);
  }
  return instances;
}

cv::Mat PersonSegmenter::Instances(const cv::Mat& bgr) const { return InstancesFromProbabilities(Predict(bgr), options_); }

void MaskOverlap::Add(const cv::Mat& predicted_mask, const cv::Mat& truth_mask) {
  if (predicted_mask.size() != truth_mask.size())
    throw InputError("MaskOverlap: predicted and true masks differ in size");
  const cv::Mat p = predicted_mask != 0, t = truth_mask != 0;
  intersection += cv::countNonZero(p & t);
  predicted += cv::countNonZero(p);
  truth += cv::countNonZero(t);
}

double MaskOverlap::Iou() const {
  const int64_t uni = predicted + truth - intersection;
  return uni > 0 ? static_cast<double>(intersection) / uni : 1.0;
}
double MaskOverlap::Precision() const { return predicted > 0 ? static_cast<double>(intersection) / predicted : 1.0; }
double MaskOverlap::Recall() const { return truth > 0 ? static_cast<double>(intersection) / truth : 1.0; }

}  // namespace dnd
