#pragma once
// Pose-guided 2D-3D matching ("active search", Sattler, Leibe & Kobbelt, ECCV 2012;
// "Efficient & Effective Prioritized Matching for Large-Scale Image-Based
// Localization", TPAMI 2017): the map points seen by database images near an
// estimated pose are projected into the query, each query keypoint is matched only
// against points projected within a radius (ratio test among them), and the pose is
// re-estimated on the enlarged set by the localiser. It recovers correspondences
// that image-to-image matching misses (frames half covered by people, where the
// first set is few and clustered).
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/features.h"
#include "core/rigid3.h"
#include "localize/matching.h"
#include "mapping/map_bundle.h"

namespace dnd {

struct ActiveSearchOptions {
  int rounds = 3;  // re-matching rounds per hypothesis; 0 disables active search
  // Search window around each projection, as an angle (the pose's uncertainty;
  // converted with the query camera's focal length): the first round uses the
  // initial radius (the first pose can be well off when its correspondences are
  // clustered), each later round halves it down to radius_deg. At TUM's 517 px
  // focal length 4.5 and 1.15 deg are 41 and 10 px; at the synthetic venue's
  // 256 px, 20 and 5 px.
  double initial_radius_deg = 4.5;
  double radius_deg = 1.15;
  double ratio = 0.8;                    // Lowe ratio between the two best points
  double max_descriptor_distance = 0.7;  // L2 on unit RootSIFT; lone candidates
  // The points searched: those of the retrieved images and of every database image
  // whose centre is within this distance of the hypothesis (a bound on the work in
  // large venues).
  double max_distance_m = 30.0;
  double ransac_px = 4.0;  // LO-RANSAC / inlier threshold on the new set
  // A query keypoint is compared only with the observations whose visual word (of
  // the retrieval vocabulary) is among its this many nearest words; 0 = all.
  int words = 3;
  // A first RANSAC model with at least this many inliers (and a stable refinement)
  // skips active search, whose gains are on queries with few, clustered matches: on
  // TUM (hundreds of inliers) it halves the CPU time after features and leaves the
  // accuracy as it is; 0 = always search.
  int skip_inliers = 150;
  // The first RANSAC's runner-up poses (AbsolutePoseOptions::ransac.max_alternatives)
  // are verified by active search as well when they explain at least this fraction
  // of its best model's inliers: a small, far patch of matches admits a second,
  // flipped pose that MSAC may prefer, while only the right one finds more matches
  // around it.
  double min_alternative_inlier_fraction = 0.5;
  bool Check(std::string* why) const;
};

// One database image as the matchers need it: only the keypoints that see a 3D
// point (the others cannot give 2D-3D correspondences and would only dilute the
// ratio test).
struct DatabaseImageIndex {
  std::vector<int32_t> point_ids;  // per indexed row
  std::vector<int> words;          // nearest visual word per indexed row (empty: no word filter)
  std::unique_ptr<DescriptorIndex> index;  // unit float descriptors of the indexed rows
};

// The query as active search reads it.
struct ActiveSearchQuery {
  const Features* features = nullptr;
  const cv::Mat* descriptors = nullptr;    // unit float RootSIFT, one row per keypoint
  const std::vector<int>* words = nullptr; // row-major keypoints x nearest words; empty = no word filter
  const Camera* camera = nullptr;
};

// Matches a query to the points of `map` around a pose. Holds references to the
// map and the database indices (which must outlive it); Match is const and
// thread-safe.
class ActiveSearch {
 public:
  ActiveSearch(const MapBundle& map, const std::vector<DatabaseImageIndex>& database,
               const ActiveSearchOptions& options, bool parallel);
  // The 2D-3D correspondences found around `cam_from_world` within `radius_px`
  // (one per map point, in map-image order): `retrieved` are the database images
  // whose points are searched whatever their distance.
  void Match(const ActiveSearchQuery& query, const Rigid3d& cam_from_world, const std::vector<int>& retrieved,
             double radius_px, std::vector<Eigen::Vector2d>* pixels,
             std::vector<Eigen::Vector3d>* points_in_world) const;

 private:
  const MapBundle& map_;
  const std::vector<DatabaseImageIndex>& database_;
  ActiveSearchOptions options_;
  bool parallel_;
  std::vector<Eigen::Vector3d> image_centers_;  // database camera centres (world)
};

}  // namespace dnd
