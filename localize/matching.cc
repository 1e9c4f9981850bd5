#include "localize/matching.h"

#include <cmath>
#include <cstdlib>
#include <limits>
#include <mutex>

#include <flann/flann.hpp>

#include "core/error.h"

namespace dnd {

bool MatchingOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) { if (why) *why = m; return false; };
  if (!(ratio_test > 0 && ratio_test <= 1)) return fail("ratio_test must be in (0, 1]");
  if (kdtree_count < 1) return fail("kdtree_count must be >= 1");
  if (checks < 1) return fail("checks must be >= 1");
  return true;
}

struct DescriptorIndex::Impl {
  std::unique_ptr<flann::Index<flann::L2<float>>> index;
};

namespace {
// FLANN's randomised trees draw from std::rand; seeding it just before a build,
// under a lock, makes the forest a function of the seed.
std::mutex& FlannBuildMutex() {
  static std::mutex m;
  return m;
}
}  // namespace

DescriptorIndex::DescriptorIndex(const cv::Mat& descriptors, Kind kind, const MatchingOptions& options)
    : impl_(std::make_unique<Impl>()) {
  if (!descriptors.empty() && (descriptors.type() != CV_32F || descriptors.cols != 128)) {
    throw InputError("DescriptorIndex: descriptors must be N x 128 CV_32F");
  }
  descriptors_ = descriptors.clone();  // owned and continuous: FLANN keeps a pointer
  if (descriptors_.rows == 0) return;
  flann::Matrix<float> data(descriptors_.ptr<float>(), descriptors_.rows, 128);
  if (kind == Kind::kRandomizedForest) {
    std::lock_guard<std::mutex> lock(FlannBuildMutex());
    std::srand(static_cast<unsigned>(options.seed * 2654435761u + 12345u));
    impl_->index = std::make_unique<flann::Index<flann::L2<float>>>(
        data, flann::KDTreeIndexParams(options.kdtree_count));
    impl_->index->buildIndex();
  } else {
    impl_->index = std::make_unique<flann::Index<flann::L2<float>>>(data, flann::KDTreeSingleIndexParams(12));
    impl_->index->buildIndex();
  }
}

DescriptorIndex::~DescriptorIndex() = default;

void DescriptorIndex::Search(const cv::Mat& queries, int knn, int checks, std::vector<int>* indices,
                             std::vector<float>* squared_distances) const {
  const int m = queries.rows;
  indices->assign(static_cast<size_t>(m) * knn, -1);
  squared_distances->assign(static_cast<size_t>(m) * knn, std::numeric_limits<float>::infinity());
  if (m == 0 || !impl_->index) return;
  const int k = std::min(knn, descriptors_.rows);
  cv::Mat q = queries.isContinuous() ? queries : queries.clone();
  flann::Matrix<float> query_matrix(const_cast<float*>(q.ptr<float>()), m, 128);
  std::vector<int> idx(static_cast<size_t>(m) * k);
  std::vector<float> dist(static_cast<size_t>(m) * k);
  flann::Matrix<int> idx_matrix(idx.data(), m, k);
  flann::Matrix<float> dist_matrix(dist.data(), m, k);
  flann::SearchParams params(checks);
  params.cores = 1;  // callers parallelise over queries
  impl_->index->knnSearch(query_matrix, idx_matrix, dist_matrix, k, params);
  for (int r = 0; r < m; ++r) {
    for (int j = 0; j < k; ++j) {
      (*indices)[r * knn + j] = idx[r * k + j];
      (*squared_distances)[r * knn + j] = dist[r * k + j];
    }
  }
}

std::vector<DescriptorMatch> MatchDescriptors(const DescriptorIndex& query,
                                              const DescriptorIndex& database,
                                              const MatchingOptions& options) {
  std::vector<DescriptorMatch> matches;
  if (query.size() == 0 || database.size() == 0) return matches;
  std::vector<int> idx;
  std::vector<float> d2;
  database.Search(query.descriptors(), 2, options.checks, &idx, &d2);
  const double ratio2 = options.ratio_test * options.ratio_test;
  std::vector<DescriptorMatch> candidates;
  for (int q = 0; q < query.size(); ++q) {
    const int best = idx[2 * q];
    if (best < 0) continue;
    const float first = d2[2 * q], second = d2[2 * q + 1];
    // With a single database descriptor there is no second neighbour: no ratio.
    if (idx[2 * q + 1] >= 0 && !(first < ratio2 * second)) continue;
    candidates.push_back({q, best, std::sqrt(std::max(0.f, first))});
  }
  if (!options.mutual_check || candidates.empty()) return candidates;

  cv::Mat back(static_cast<int>(candidates.size()), 128, CV_32F);
  for (size_t i = 0; i < candidates.size(); ++i) {
    database.descriptors().row(candidates[i].database_index).copyTo(back.row(static_cast<int>(i)));
  }
  std::vector<int> back_idx;
  std::vector<float> back_d2;
  query.Search(back, 1, options.checks, &back_idx, &back_d2);
  matches.reserve(candidates.size());
  for (size_t i = 0; i < candidates.size(); ++i) {
    if (back_idx[i] == candidates[i].query_index) matches.push_back(candidates[i]);
  }
  return matches;
}

}  // namespace dnd
