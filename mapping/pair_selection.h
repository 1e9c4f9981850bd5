#pragma once
// Which image pairs to match, instead of all N^2: sequential overlap (capture
// order), pose-based neighbours when poses are known (close camera centres looking
// the same way), and appearance-based pairs for loop closures (a small seeded
// bag of visual words over RootSIFT with tf-idf weighting, Sivic & Zisserman,
// "Video Google", ICCV 2003).
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>

#include "core/rigid3.h"

namespace dnd {

struct PairSelectionOptions {
  int sequential_overlap = 5;       // each image with the next N in capture order
  int pose_neighbors = 8;           // plus its N nearest by camera centre (poses known)
  double max_pose_distance_m = 4.0;  // pose neighbours farther than this are skipped
  double max_view_angle_deg = 60.0;  // ... and those whose optical axes differ more
  int retrieval_neighbors = 3;      // plus its N most similar by visual words (0 = off;
                                    // BuildMap uses them only when poses are unknown)
  int vocabulary_size = 256;        // visual words for retrieval pairs
  uint64_t seed = 0;                // k-means seed for the vocabulary
  // All pairs when there are at most this many images (0 = never): for a small
  // recording, N(N-1)/2 pairs cost little and give the SfM every loop closure.
  // MapBuildOptions sets 60; BuildMap uses it only when poses are unknown (known
  // poses find revisits by pose).
  int exhaustive_up_to = 0;
  bool Check(std::string* why) const;
};

// Unordered pairs (i < j), sorted, without duplicates. `cam_from_world` (one per
// image, capture order) enables pose neighbours; `descriptors` (N x 128 CV_8U per
// image) enables retrieval pairs. Either may be empty.
std::vector<std::pair<int, int>> SelectImagePairs(int num_images,
                                                  const std::vector<Rigid3d>& cam_from_world,
                                                  const std::vector<cv::Mat>& descriptors,
                                                  const PairSelectionOptions& options);

}  // namespace dnd
