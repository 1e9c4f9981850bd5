#pragma once
// 2D-2D descriptor matching between a query and a database image with FLANN
// (Muja & Lowe, "Scalable Nearest Neighbor Algorithms for High Dimensional Data",
// TPAMI 2014): a randomised k-d forest per database image (built once when the map
// loads), Lowe's ratio test on the two nearest neighbours (IJCV 2004), and a mutual
// (cross) check against a k-d tree over the query's descriptors.
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace dnd {

struct MatchingOptions {
  double ratio_test = 0.8;   // keep when d1 / d2 < ratio (L2 distances)
  bool mutual_check = true;  // keep only when the query descriptor is also the database one's nearest
  int kdtree_count = 4;      // randomised trees per database image
  int checks = 128;          // leaves visited per search (accuracy / speed)
  uint64_t seed = 0;         // for the randomised trees
  bool Check(std::string* why) const;
};

// An approximate nearest-neighbour index over one set of float descriptors
// (N x 128, CV_32F). Owns a copy of the data. Search is const and thread-safe.
class DescriptorIndex {
 public:
  enum class Kind {
    kRandomizedForest,  // database images: built once, searched by every query
    kSingleTree,        // query images: built per query, deterministic without a seed
  };
  DescriptorIndex(const cv::Mat& descriptors, Kind kind, const MatchingOptions& options);
  ~DescriptorIndex();
  DescriptorIndex(const DescriptorIndex&) = delete;
  DescriptorIndex& operator=(const DescriptorIndex&) = delete;

  int size() const { return descriptors_.rows; }
  const cv::Mat& descriptors() const { return descriptors_; }
  // For each row of `queries` (M x 128 CV_32F), the `knn` nearest rows (indices,
  // -1 when fewer exist) and squared L2 distances, row-major M x knn.
  void Search(const cv::Mat& queries, int knn, int checks, std::vector<int>* indices,
              std::vector<float>* squared_distances) const;

 private:
  struct Impl;
  cv::Mat descriptors_;
  std::unique_ptr<Impl> impl_;
};

struct DescriptorMatch {
  int query_index = -1;     // row in the query descriptors
  int database_index = -1;  // row in the database descriptors
  float distance = 0.f;     // L2 distance between the (unit) descriptors
};

// Matches `query` against `database` (both DescriptorIndex over unit float
// descriptors). `query_index` is only searched when options.mutual_check.
std::vector<DescriptorMatch> MatchDescriptors(const DescriptorIndex& query,
                                              const DescriptorIndex& database,
                                              const MatchingOptions& options);

}  // namespace dnd
