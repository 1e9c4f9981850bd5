#pragma once
// 2D-2D descriptor matching between a query and a database image with FLANN
// (Muja & Lowe, "Scalable Nearest Neighbor Algorithms for High Dimensional Data",
// TPAMI 2014): a randomised k-d forest per database image (built once when the map
// loads), Lowe's ratio test on the two nearest neighbours (IJCV 2004), and a mutual
// (cross) check against an index over the query's descriptors.
//
// The forests are OpenCV's copy of FLANN (cvflann): its randomised trees draw from
// OpenCV's thread-local RNG, which is seeded per build, so an index (and every match
// found through it) is a function of the descriptors and the seed. Debian's libflann
// shuffles with std::random_device instead, which made localisation differ from run
// to run.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace dnd {

struct MatchingOptions {
  double ratio_test = 0.8;   // keep when d1 / d2 < ratio (L2 distances)
  bool mutual_check = true;  // keep only when the query descriptor is also the database one's nearest
  int kdtree_count = 4;      // randomised trees per database image
  int checks = 32;           // leaves visited per database search (accuracy / speed)
  // Leaves visited per backward (mutual-check) search in the query's index, a
  // one-tree randomised forest; 0 = exact search in a single k-d tree (slower: a
  // 128-D exact search visits most leaves).
  int mutual_checks = 16;
  // Up to this many query x database descriptor pairs the match is exact instead:
  // one GEMM of the unit descriptors (as COLMAP's CPU matcher), whose cost grows with
  // the pairs while a FLANN search costs about the same per query descriptor
  // (~7 ns per pair against ~7 us per 32-leaf search on this machine: even at ~1000
  // database descriptors). 0 = always FLANN.
  int64_t exhaustive_max_pairs = 1000000;
  uint64_t seed = 0;         // for the randomised trees
  bool Check(std::string* why) const;
};

// An approximate nearest-neighbour index over one set of float descriptors
// (N x 128, CV_32F). Owns a copy of the data. Search is const and thread-safe.
class DescriptorIndex {
 public:
  enum class Kind {
    kRandomizedForest,  // approximate (options.kdtree_count seeded trees, `checks` leaves per search)
    kExact,             // a single k-d tree searched exactly (`checks` is ignored)
  };
  DescriptorIndex(const cv::Mat& descriptors, Kind kind, int num_trees, uint64_t seed);
  // The index the matcher searches for a database image (kRandomizedForest with
  // options.kdtree_count trees) ...
  static std::unique_ptr<DescriptorIndex> ForDatabase(const cv::Mat& descriptors, const MatchingOptions& options);
  // ... and for a query, searched only by the mutual check: one seeded tree, or an
  // exact tree when options.mutual_checks == 0.
  static std::unique_ptr<DescriptorIndex> ForQuery(const cv::Mat& descriptors, const MatchingOptions& options);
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
// descriptors). `query_index` is only searched when options.mutual_check (with
// options.mutual_checks leaves); small pairs of sets are matched exactly
// (options.exhaustive_max_pairs). Matches come in query row order.
std::vector<DescriptorMatch> MatchDescriptors(const DescriptorIndex& query,
                                              const DescriptorIndex& database,
                                              const MatchingOptions& options);

}  // namespace dnd
