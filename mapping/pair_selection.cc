#include "mapping/pair_selection.h"

#include <algorithm>
#include <cmath>
#include <set>

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>

#include "core/error.h"

namespace dnd {
namespace {

// Visual-word histograms (tf-idf, L2-normalised) per image; similarity = dot product.
std::vector<std::vector<std::pair<int, float>>> BagOfWords(const std::vector<cv::Mat>& descriptors,
                                                           int vocabulary_size, uint64_t seed) {
  const int n = static_cast<int>(descriptors.size());
  // A fixed-size, seeded sample keeps k-means cheap for long recordings.
  cv::RNG rng(seed ? seed : 0x9e3779b97f4a7c15ull);
  cv::Mat sample;
  const int per_image = std::max(20, 20000 / std::max(1, n));
  for (const cv::Mat& d : descriptors) {
    if (d.empty()) continue;
    for (int k = 0; k < std::min(per_image, d.rows); ++k) {
      cv::Mat row;
      d.row(rng.uniform(0, d.rows)).convertTo(row, CV_32F);
      sample.push_back(row);
    }
  }
  std::vector<std::vector<std::pair<int, float>>> bows(n);
  const int k = std::min(vocabulary_size, sample.rows / 4);
  if (k < 2) return bows;
  cv::Mat labels, centres;
  cv::theRNG().state = seed ? seed : 0x9e3779b97f4a7c15ull;
  cv::kmeans(sample, k, labels, cv::TermCriteria(cv::TermCriteria::COUNT, 10, 0), 1, cv::KMEANS_PP_CENTERS,
             centres);
  std::vector<std::vector<float>> tf(n, std::vector<float>(k, 0.f));
  std::vector<int> df(k, 0);
  for (int i = 0; i < n; ++i) {
    if (descriptors[i].empty()) continue;
    // At most 500 words per image are enough to rank similar views, and keep the
    // assignment (brute force against the centres) cheap.
    cv::Mat d;
    descriptors[i].rowRange(0, std::min(500, descriptors[i].rows)).convertTo(d, CV_32F);
    std::vector<cv::DMatch> nearest;
    cv::BFMatcher(cv::NORM_L2).match(d, centres, nearest);
    for (const cv::DMatch& m : nearest) tf[i][m.trainIdx] += 1.f;
    for (int c = 0; c < k; ++c)
      if (tf[i][c] > 0) ++df[c];
  }
  for (int i = 0; i < n; ++i) {
    double norm2 = 0;
    for (int c = 0; c < k; ++c) {
      if (tf[i][c] == 0) continue;
      tf[i][c] *= static_cast<float>(std::log(static_cast<double>(n) / df[c]));
      norm2 += tf[i][c] * tf[i][c];
    }
    if (norm2 <= 0) continue;
    const float inv = static_cast<float>(1.0 / std::sqrt(norm2));
    for (int c = 0; c < k; ++c)
      if (tf[i][c] != 0) bows[i].push_back({c, tf[i][c] * inv});
  }
  return bows;
}

float Dot(const std::vector<std::pair<int, float>>& a, const std::vector<std::pair<int, float>>& b) {
  float s = 0;
  size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (a[i].first < b[j].first) ++i;
    else if (a[i].first > b[j].first) ++j;
    else s += a[i++].second * b[j++].second;
  }
  return s;
}

}  // namespace

bool PairSelectionOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (exhaustive_up_to < 0) return fail("exhaustive_up_to must be >= 0");
  if (sequential_overlap < 0 || pose_neighbors < 0 || retrieval_neighbors < 0)
    return fail("pair counts must be >= 0");
  if (sequential_overlap + pose_neighbors + retrieval_neighbors == 0)
    return fail("at least one pair source must be enabled");
  if (!(max_pose_distance_m > 0)) return fail("max_pose_distance_m must be > 0");
  if (!(max_view_angle_deg > 0 && max_view_angle_deg <= 180)) return fail("max_view_angle_deg must be in (0, 180]");
  if (vocabulary_size < 2) return fail("vocabulary_size must be >= 2");
  return true;
}

std::vector<std::pair<int, int>> SelectImagePairs(int num_images, const std::vector<Rigid3d>& cam_from_world,
                                                  const std::vector<cv::Mat>& descriptors,
                                                  const PairSelectionOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("pair selection options: " + why);
  std::set<std::pair<int, int>> pairs;
  auto add = [&](int i, int j) {
    if (i == j) return;
    pairs.insert({std::min(i, j), std::max(i, j)});
  };
  if (num_images <= options.exhaustive_up_to) {
    std::vector<std::pair<int, int>> all;
    for (int i = 0; i < num_images; ++i)
      for (int j = i + 1; j < num_images; ++j) all.push_back({i, j});
    return all;
  }
  for (int i = 0; i < num_images; ++i)
    for (int d = 1; d <= options.sequential_overlap && i + d < num_images; ++d) add(i, i + d);

  if (!cam_from_world.empty() && options.pose_neighbors > 0) {
    if (static_cast<int>(cam_from_world.size()) != num_images)
      throw InternalError("SelectImagePairs: one pose per image expected");
    std::vector<Eigen::Vector3d> centres(num_images), axes(num_images);
    for (int i = 0; i < num_images; ++i) {
      centres[i] = CameraCenterInWorld(cam_from_world[i]);
      axes[i] = cam_from_world[i].rotation.conjugate() * Eigen::Vector3d::UnitZ();
    }
    const double cos_max = std::cos(options.max_view_angle_deg * M_PI / 180.0);
    for (int i = 0; i < num_images; ++i) {
      std::vector<std::pair<double, int>> cands;
      for (int j = 0; j < num_images; ++j) {
        if (j == i) continue;
        const double dist = (centres[i] - centres[j]).norm();
        if (dist > options.max_pose_distance_m || axes[i].dot(axes[j]) < cos_max) continue;
        // Distance plus a view-angle penalty (1 m per radian) ranks views that see
        // the same surfaces first.
        const double angle = std::acos(std::clamp(axes[i].dot(axes[j]), -1.0, 1.0));
        cands.push_back({dist + angle, j});
      }
      std::sort(cands.begin(), cands.end());
      for (int k = 0; k < std::min<int>(options.pose_neighbors, cands.size()); ++k) add(i, cands[k].second);
    }
  }

  if (!descriptors.empty() && options.retrieval_neighbors > 0 && num_images > 2) {
    if (static_cast<int>(descriptors.size()) != num_images)
      throw InternalError("SelectImagePairs: one descriptor matrix per image expected");
    const auto bows = BagOfWords(descriptors, options.vocabulary_size, options.seed);
    for (int i = 0; i < num_images; ++i) {
      std::vector<std::pair<float, int>> sims;
      for (int j = 0; j < num_images; ++j)
        if (j != i && std::abs(j - i) > options.sequential_overlap) sims.push_back({-Dot(bows[i], bows[j]), j});
      std::sort(sims.begin(), sims.end());
      for (int k = 0; k < std::min<int>(options.retrieval_neighbors, sims.size()); ++k)
        if (sims[k].first < 0) add(i, sims[k].second);
    }
  }
  return {pairs.begin(), pairs.end()};
}

}  // namespace dnd
