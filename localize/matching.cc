#include "localize/matching.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Core>
#include <opencv2/flann.hpp>

#include "core/error.h"
#include "localize/internal/descriptor_dots.h"

namespace dnd {

bool MatchingOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) { if (why) *why = m; return false; };
  if (!(ratio_test > 0 && ratio_test <= 1)) return fail("ratio_test must be in (0, 1]");
  if (kdtree_count < 1) return fail("kdtree_count must be >= 1");
  if (checks < 1) return fail("checks must be >= 1");
  if (mutual_checks < 0) return fail("mutual_checks must be >= 0 (0 = exact)");
  if (exhaustive_max_pairs < 0) return fail("exhaustive_max_pairs must be >= 0");
  return true;
}

struct DescriptorIndex::Impl {
  std::unique_ptr<cvflann::NNIndex<cvflann::L2<float>>> index;
};

DescriptorIndex::DescriptorIndex(const cv::Mat& descriptors, Kind kind, int num_trees, uint64_t seed)
    : impl_(std::make_unique<Impl>()) {
  if (!descriptors.empty() && (descriptors.type() != CV_32F || descriptors.cols != 128)) {
    throw InputError("DescriptorIndex: descriptors must be N x 128 CV_32F");
  }
  if (num_trees < 1) throw InputError("DescriptorIndex: num_trees must be >= 1");
  descriptors_ = descriptors.clone();  // owned and continuous: FLANN keeps a pointer
  if (descriptors_.rows == 0) return;
  const cvflann::Matrix<float> data(descriptors_.ptr<float>(), descriptors_.rows, 128);
  if (kind == Kind::kRandomizedForest) {
    // cvflann draws the shuffles and split dimensions from cv::theRNG(), which is
    // per thread: seeding it around the build makes the forest a function of `seed`
    // without a lock, and restoring it leaves the caller's stream untouched.
    cv::RNG& rng = cv::theRNG();
    const cv::RNG saved = rng;
    rng = cv::RNG(seed * 0x9E3779B97F4A7C15ull + 0x632BE59BD9B4E019ull);
    impl_->index = std::make_unique<cvflann::KDTreeIndex<cvflann::L2<float>>>(
        data, cvflann::KDTreeIndexParams(num_trees));
    impl_->index->buildIndex();
    rng = saved;
  } else {
    impl_->index = std::make_unique<cvflann::KDTreeSingleIndex<cvflann::L2<float>>>(
        data, cvflann::KDTreeSingleIndexParams(12, false));
    impl_->index->buildIndex();
  }
}

std::unique_ptr<DescriptorIndex> DescriptorIndex::ForDatabase(const cv::Mat& descriptors,
                                                              const MatchingOptions& options) {
  return std::make_unique<DescriptorIndex>(descriptors, Kind::kRandomizedForest, options.kdtree_count,
                                           options.seed);
}

std::unique_ptr<DescriptorIndex> DescriptorIndex::ForQuery(const cv::Mat& descriptors,
                                                           const MatchingOptions& options) {
  return std::make_unique<DescriptorIndex>(
      descriptors, options.mutual_checks > 0 ? Kind::kRandomizedForest : Kind::kExact, 1, options.seed);
}

DescriptorIndex::~DescriptorIndex() = default;

void DescriptorIndex::Search(const cv::Mat& queries, int knn, int checks, std::vector<int>* indices,
                             std::vector<float>* squared_distances) const {
  const int m = queries.rows;
  indices->assign(static_cast<size_t>(m) * knn, -1);
  squared_distances->assign(static_cast<size_t>(m) * knn, std::numeric_limits<float>::infinity());
  if (m == 0 || !impl_->index) return;
  if (queries.type() != CV_32F || queries.cols != 128) {
    throw InputError("DescriptorIndex::Search: queries must be M x 128 CV_32F");
  }
  const int k = std::min(knn, descriptors_.rows);
  const cvflann::SearchParams params(std::max(1, checks), 0.f, true);
  cvflann::KNNSimpleResultSet<float> result(k);
  for (int r = 0; r < m; ++r) {
    result.init(indices->data() + static_cast<size_t>(r) * knn, squared_distances->data() + static_cast<size_t>(r) * knn);
    impl_->index->findNeighbors(result, queries.ptr<float>(r), params);
  }
}

namespace {

using RowMatrixXf = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Exact matching through one GEMM of the unit descriptors: |a - b|^2 = 2 - 2 a.b.
// The same score matrix gives both directions, so the mutual check is exact too.
std::vector<DescriptorMatch> MatchExhaustive(const cv::Mat& query, const cv::Mat& database,
                                             const MatchingOptions& options) {
  const int nq = query.rows, nd = database.rows;
  RowMatrixXf dots(nq, nd);
  DescriptorDots(query.ptr<float>(), nq, database.ptr<float>(), nd, dots.data());
  std::vector<float> column_best(nd, -std::numeric_limits<float>::infinity());
  std::vector<int> column_arg(nd, -1);
  std::vector<int> row_best(nq, -1);
  std::vector<float> row_first(nq), row_second(nq);
  for (int r = 0; r < nq; ++r) {
    const float* row = dots.data() + static_cast<size_t>(r) * nd;
    float first = -std::numeric_limits<float>::infinity(), second = first;
    int best = -1;
    for (int c = 0; c < nd; ++c) {
      const float v = row[c];
      if (v > first) {
        second = first;
        first = v;
        best = c;
      } else if (v > second) {
        second = v;
      }
      if (v > column_best[c]) {
        column_best[c] = v;
        column_arg[c] = r;
      }
    }
    row_best[r] = best;
    row_first[r] = first;
    row_second[r] = second;
  }
  const double ratio2 = options.ratio_test * options.ratio_test;
  std::vector<DescriptorMatch> matches;
  for (int r = 0; r < nq; ++r) {
    const int best = row_best[r];
    if (best < 0) continue;
    const float first = std::max(0.f, 2.f - 2.f * row_first[r]);
    // With a single database descriptor there is no second neighbour: no ratio.
    if (nd > 1 && !(first < ratio2 * std::max(0.f, 2.f - 2.f * row_second[r]))) continue;
    if (options.mutual_check && column_arg[best] != r && column_best[best] > row_first[r]) continue;
    matches.push_back({r, best, std::sqrt(first)});
  }
  return matches;
}

}  // namespace

std::vector<DescriptorMatch> MatchDescriptors(const DescriptorIndex& query,
                                              const DescriptorIndex& database,
                                              const MatchingOptions& options) {
  std::vector<DescriptorMatch> matches;
  if (query.size() == 0 || database.size() == 0) return matches;
  if (static_cast<int64_t>(query.size()) * database.size() <= options.exhaustive_max_pairs) {
    return MatchExhaustive(query.descriptors(), database.descriptors(), options);
  }
  std::vector<int> idx;
  std::vector<float> d2;
  database.Search(query.descriptors(), 2, options.checks, &idx, &d2);
  const double ratio2 = options.ratio_test * options.ratio_test;
  std::vector<DescriptorMatch> candidates;
  std::vector<float> candidate_d2;
  for (int q = 0; q < query.size(); ++q) {
    const int best = idx[2 * q];
    if (best < 0) continue;
    const float first = d2[2 * q], second = d2[2 * q + 1];
    // With a single database descriptor there is no second neighbour: no ratio.
    if (idx[2 * q + 1] >= 0 && !(first < ratio2 * second)) continue;
    candidates.push_back({q, best, std::sqrt(std::max(0.f, first))});
    candidate_d2.push_back(first);
  }
  if (!options.mutual_check || candidates.empty()) return candidates;

  cv::Mat back(static_cast<int>(candidates.size()), 128, CV_32F);
  for (size_t i = 0; i < candidates.size(); ++i) {
    database.descriptors().row(candidates[i].database_index).copyTo(back.row(static_cast<int>(i)));
  }
  std::vector<int> back_idx;
  std::vector<float> back_d2;
  query.Search(back, 1, options.mutual_checks, &back_idx, &back_d2);
  matches.reserve(candidates.size());
  for (size_t i = 0; i < candidates.size(); ++i) {
    // Rejected only when the backward search found a query descriptor strictly
    // closer to the database one. An approximate search that misses the query
    // descriptor itself (and returns a farther one) therefore never rejects a true
    // mutual match; with the exact index this is the plain mutual check (ties kept).
    const bool mutual = back_idx[i] == candidates[i].query_index || !(back_d2[i] < candidate_d2[i]);
    if (mutual) matches.push_back(candidates[i]);
  }
  return matches;
}

}  // namespace dnd
