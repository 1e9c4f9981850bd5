#include "depth/people/segmenter_agreement.h"

#include <algorithm>

#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/depth_io.h"
#include "datasets/kapture.h"

namespace dnd {

SegmenterAgreement MeasureSegmenterAgreement(const PersonSegmenter& segmenter, const fs::path& recording,
                                             const fs::path& masks_root, int max_frames) {
  if (max_frames < 1) throw InputError("segmenter agreement: max_frames must be >= 1");
  const Kapture kapture = ReadKapture(recording);
  const size_t n = kapture.records_camera.size();
  const size_t take = std::min<size_t>(n, static_cast<size_t>(max_frames));
  SegmenterAgreement agreement;
  for (size_t k = 0; k < take; ++k) {
    const KaptureRecord& record = kapture.records_camera[k * n / take];
    const cv::Mat image = ReadImage(RecordPath(recording, record).string());
    const cv::Mat predicted = segmenter.Instances(image);
    cv::Mat truth = ReadMaskIfPresent(masks_root, record.path);
    if (truth.empty()) truth = cv::Mat::zeros(predicted.size(), CV_16U);
    if (truth.size() != predicted.size()) cv::resize(truth, truth, predicted.size(), 0, 0, cv::INTER_NEAREST);
    agreement.overlap.Add(predicted, truth);
    ++agreement.frames;
  }
  return agreement;
}

}  // namespace dnd
