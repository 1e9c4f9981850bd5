#pragma once
// Ground truth for image retrieval, from the map itself: which database images
// truly see what a query sees, and recall@k of a ranked shortlist against it.
//
// A database image is relevant to a query when at least `min_shared_points` of the
// map points it observes are visible from the query's ground-truth pose: in front
// of the camera and inside its image, confirmed by the query's ground-truth depth
// at that pixel (so points behind walls or behind people do not count), and seen
// from both cameras at a similar angle and distance (SIFT does not match across a
// large change of viewpoint or scale, so an image that sees the same wall from the
// opposite end of the hall does not help the query). This is co-visibility at the
// ground-truth pose (issue 19 item 3), not a distance between camera centres: two
// cameras 1 m apart looking opposite ways see nothing in common, two cameras 8 m
// apart looking down the same corridor do. Measured in docs/localize.md
// (#larger-maps-retrieval-recall-and-colmap-by-preset).
#include <vector>

#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/rigid3.h"
#include "mapping/map_bundle.h"

namespace dnd {

struct RetrievalRelevanceOptions {
  // A database image is relevant when this many of its points are visible from the
  // query (20 = LocalizerOptions::min_inliers: fewer cannot register the query).
  int min_shared_points = 20;
  // A point agrees with the query's depth d (metres) at its pixel when its z-depth
  // is within max(depth_tolerance_m, depth_tolerance_rel * d) of d. Pixels without
  // depth (0) confirm nothing.
  double depth_tolerance_m = 0.05;
  double depth_tolerance_rel = 0.05;
  // Largest angle at the point between the rays to the two camera centres, degrees,
  // and largest ratio of the two cameras' distances to the point (either way round):
  // about where SIFT stops matching, at 50-60 deg of viewpoint change and 2-4x of
  // scale in Mikolajczyk & Schmid's evaluation (PAMI 2005, graffiti and boat
  // sequences). On the venue preset 45 deg / 3x left 28 of 120 queries without a
  // relevant image, 16 of them localised with ~100 inliers; 60 deg / 4x left 7
  // (docs/localize.md#larger-maps-retrieval-recall-and-colmap-by-preset has the
  // sensitivity).
  double max_view_angle_deg = 60.0;
  double max_distance_ratio = 4.0;
  bool Check(std::string* why) const;
};

// Per database image (MapBundle::images order), how many of its observed points
// (distinct point ids) are visible from `cam_from_world` through `camera`, as
// described above. `depth` is the query's ground-truth z-depth (CV_32FC1 metres at
// the camera's resolution, 0 = none); an empty Mat skips the depth test (every
// point in the image's field of view counts, occluded or not). Throws InputError
// when the options fail Check, the camera is invalid, or `depth` is not CV_32FC1 of
// the camera's size.
std::vector<int> CovisiblePointsPerImage(const MapBundle& map, const Camera& camera, const Rigid3d& cam_from_world,
                                         const cv::Mat& depth, const RetrievalRelevanceOptions& options = {});

// The indices of the images with at least `min_shared_points` in `covisible`.
std::vector<int> RelevantImages(const std::vector<int>& covisible, int min_shared_points);

struct RecallAtK {
  std::vector<int> k;          // the cut-offs, as given
  std::vector<double> recall;  // per cut-off: share of judged queries with a relevant image in the top k
  int queries = 0;             // all queries given
  int judged = 0;              // queries with at least one relevant image (the denominator)
};

// recall@k over queries: query q counts when it has at least one relevant image
// (relevant[q] non-empty), and is a hit at k when ranked[q]'s first k entries
// (best first; fewer when shorter) hold one of relevant[q]. Throws InputError when
// the two lists differ in length or a k is < 1.
RecallAtK ComputeRecallAtK(const std::vector<std::vector<int>>& ranked, const std::vector<std::vector<int>>& relevant,
                           const std::vector<int>& k);

}  // namespace dnd
