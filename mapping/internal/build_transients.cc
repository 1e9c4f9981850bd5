#include "mapping/internal/build_transients.h"

#include <opencv2/imgproc.hpp>

#include "datasets/kapture.h"

namespace dnd::internal {
namespace {

// The transient test's point part: which of `positions` the recording saw through.
std::vector<char> TransientPoints(const std::vector<TransientView>& views,
                                  const std::vector<Eigen::Vector3f>& positions, const TransientTestOptions& options) {
  const std::vector<TransientPointVotes> votes = VoteOnPoints(views, positions, options);
  std::vector<char> transient(positions.size(), 0);
  for (size_t k = 0; k < votes.size(); ++k) transient[k] = IsTransient(votes[k], options);
  return transient;
}

}  // namespace

// The transient test's per-pixel part (fusion/transient_removal.h): each image's
// mover mask; then each lifted keypoint the recording saw through is unlifted (it
// would put the recording's people into the map). The test's views move to `views`, for the
// point test that follows.
void FindMovers(std::vector<BuildImage>* images, const MapBuildOptions& options,
                std::vector<TransientView>* views, MapBuildReport::Transients* report) {
  views->clear();
  for (BuildImage& im : *images) views->push_back(std::move(im.transient_view));
  const TransientPixelsResult result = FindTransientPixels(*views, options.transients);
  report->ran = true;
  report->cells_tested = result.tested_cells;
  report->cells_transient = result.transient_cells;
  for (size_t i = 0; i < images->size(); ++i) {
    BuildImage& im = (*images)[i];
    const Camera& depth_camera = (*views)[i].camera;
    cv::Mat mask = FullResolutionMask(result.cell_masks[i], depth_camera.width, depth_camera.height,
                                      options.transients);
    const int pixels = cv::countNonZero(mask);
    if (pixels == 0) continue;
    report->mask_pixels += pixels;
    ++report->masked_images;
    im.mover_mask = std::move(mask);
  }
  // Keypoints: each lifted one is put to the test at its own depth (not through the
  // grown mask, whose band around a person holds background keypoints the localiser
  // needs: on tiny seed 7 unlifting by the mask lost 2 of 15 queries at 0.1 m / 1 deg).
  // All images' keypoints in one test: the test indexes the views once per call.
  std::vector<Eigen::Vector3f> positions;
  std::vector<std::pair<size_t, size_t>> index;  // (image, keypoint)
  for (size_t i = 0; i < images->size(); ++i) {
    const LiftedKeypoints& lifted = (*images)[i].lifted;
    for (size_t k = 0; k < lifted.valid.size(); ++k)
      if (lifted.valid[k]) {
        positions.push_back(lifted.points_in_world[k].cast<float>());
        index.emplace_back(i, k);
      }
  }
  const std::vector<char> transient = TransientPoints(*views, positions, options.transients);
  for (size_t n = 0; n < transient.size(); ++n)
    if (transient[n]) {
      (*images)[index[n].first].lifted.valid[index[n].second] = 0;
      ++report->keypoints_unlifted;
    }
}

// Removes the sparse points the recording saw through, renumbering the keypoints'
// point ids. Returns how many were removed.
int64_t RemoveTransientPoints(const std::vector<TransientView>& views, const TransientTestOptions& options,
                              std::vector<MapPoint>* points, std::vector<std::vector<int32_t>>* point_ids) {
  std::vector<Eigen::Vector3f> positions;
  positions.reserve(points->size());
  for (const MapPoint& p : *points) positions.push_back(p.point_in_world);
  const std::vector<char> transient = TransientPoints(views, positions, options);
  std::vector<int32_t> new_id(points->size(), -1);
  std::vector<MapPoint> kept;
  for (size_t k = 0; k < points->size(); ++k) {
    if (transient[k]) continue;
    new_id[k] = static_cast<int32_t>(kept.size());
    kept.push_back((*points)[k]);
  }
  const int64_t removed = static_cast<int64_t>(points->size() - kept.size());
  *points = std::move(kept);
  for (std::vector<int32_t>& ids : *point_ids)
    for (int32_t& id : ids)
      if (id >= 0) id = new_id[id];
  return removed;
}

int64_t RemoveTransientDense(const std::vector<TransientView>& views, const TransientTestOptions& options,
                             std::vector<DensePoint>* dense) {
  std::vector<Eigen::Vector3f> positions;
  positions.reserve(dense->size());
  for (const DensePoint& p : *dense) positions.push_back(p.point_in_world);
  const std::vector<char> transient = TransientPoints(views, positions, options);
  size_t out = 0;
  for (size_t k = 0; k < dense->size(); ++k)
    if (!transient[k]) (*dense)[out++] = std::move((*dense)[k]);
  const int64_t removed = static_cast<int64_t>(dense->size() - out);
  dense->resize(out);
  return removed;
}

// A mover mask as the bundle stores it: 16-bit instances, one per connected region.
cv::Mat MoverInstances(const cv::Mat& mask) {
  cv::Mat labels;
  cv::connectedComponents(mask, labels, 8, CV_32S);
  cv::Mat instances;
  labels.convertTo(instances, CV_16U);
  return instances;
}

}  // namespace dnd::internal
