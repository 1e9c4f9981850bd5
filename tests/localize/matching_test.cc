// 2D-2D descriptor matching: planted correspondences among distractors are found by
// both matchers (exact GEMM and FLANN forests) with ratio and mutual checks, and a
// forest is a function of its seed.
#include "localize/matching.h"

#include <random>

#include <gtest/gtest.h>

namespace dnd {
namespace {

// Unit, non-negative rows (like RootSIFT) around a few shared centres, so that
// nearest neighbours are not trivially far apart.
cv::Mat RandomDescriptors(int n, std::mt19937* rng) {
  std::normal_distribution<float> normal;
  cv::Mat centres(8, 128, CV_32F);
  for (int i = 0; i < centres.rows * 128; ++i) centres.at<float>(i) = std::abs(normal(*rng));
  cv::Mat out(n, 128, CV_32F);
  for (int r = 0; r < n; ++r) {
    const int c = static_cast<int>((*rng)() % centres.rows);
    for (int k = 0; k < 128; ++k) out.at<float>(r, k) = std::max(0.f, centres.at<float>(c, k) + 0.8f * normal(*rng));
    cv::normalize(out.row(r), out.row(r));
  }
  return out;
}

struct Planted {
  cv::Mat query, database;
  std::vector<int> truth;  // database row per query row, -1 for distractors
};

// Query rows 0..2n/3 are noisy copies of database rows (shuffled); the rest are
// unrelated descriptors.
Planted MakePlanted(int n, uint32_t seed) {
  std::mt19937 rng(seed);
  Planted p;
  p.database = RandomDescriptors(n, &rng);
  const cv::Mat distractors = RandomDescriptors(n, &rng);
  std::vector<int> order(n);
  for (int i = 0; i < n; ++i) order[i] = i;
  std::shuffle(order.begin(), order.end(), rng);
  p.query.create(n, 128, CV_32F);
  std::normal_distribution<float> noise(0.f, 0.01f);
  for (int r = 0; r < n; ++r) {
    if (r < 2 * n / 3) {
      for (int k = 0; k < 128; ++k) {
        p.query.at<float>(r, k) = std::max(0.f, p.database.at<float>(order[r], k) + noise(rng));
      }
      cv::normalize(p.query.row(r), p.query.row(r));
      p.truth.push_back(order[r]);
    } else {
      distractors.row(r).copyTo(p.query.row(r));
      p.truth.push_back(-1);
    }
  }
  return p;
}

void ExpectPlantedFound(const std::vector<DescriptorMatch>& matches, const Planted& p, double min_found) {
  int right = 0, wrong = 0;
  for (const DescriptorMatch& m : matches) {
    if (p.truth[m.query_index] == m.database_index) ++right;
    else if (p.truth[m.query_index] >= 0) ++wrong;
  }
  int planted = 0;
  for (int t : p.truth) planted += t >= 0;
  EXPECT_GE(right, min_found * planted);
  EXPECT_EQ(wrong, 0);
  for (size_t i = 1; i < matches.size(); ++i) EXPECT_LT(matches[i - 1].query_index, matches[i].query_index);
}

TEST(Matching, ExhaustiveAndFlannFindPlantedMatches) {
  const Planted p = MakePlanted(600, 3);
  MatchingOptions exact;
  exact.exhaustive_max_pairs = int64_t(1) << 40;
  const auto query = DescriptorIndex::ForQuery(p.query, exact);
  const auto database = DescriptorIndex::ForDatabase(p.database, exact);
  const std::vector<DescriptorMatch> exhaustive = MatchDescriptors(*query, *database, exact);
  ExpectPlantedFound(exhaustive, p, 0.99);

  MatchingOptions flann = exact;
  flann.exhaustive_max_pairs = 0;
  const std::vector<DescriptorMatch> approximate = MatchDescriptors(*query, *database, flann);
  ExpectPlantedFound(approximate, p, 0.9);
  // The exact mutual check through the single exact tree agrees with the GEMM.
  MatchingOptions exact_tree = flann;
  exact_tree.mutual_checks = 0;
  const auto exact_query = DescriptorIndex::ForQuery(p.query, exact_tree);
  const std::vector<DescriptorMatch> tree = MatchDescriptors(*exact_query, *database, exact_tree);
  ExpectPlantedFound(tree, p, 0.9);
  // Distances are L2 between unit descriptors.
  for (const DescriptorMatch& m : exhaustive) {
    EXPECT_NEAR(m.distance, cv::norm(p.query.row(m.query_index), p.database.row(m.database_index)), 1e-3);
  }
}

TEST(Matching, ForestIsAFunctionOfItsSeed) {
  const Planted p = MakePlanted(800, 5);
  MatchingOptions options;
  options.exhaustive_max_pairs = 0;
  options.checks = 8;  // few leaves: the result depends on the trees
  const auto query = DescriptorIndex::ForQuery(p.query, options);
  auto run = [&](uint64_t seed) {
    MatchingOptions o = options;
    o.seed = seed;
    const auto database = DescriptorIndex::ForDatabase(p.database, o);
    std::vector<int> idx;
    std::vector<float> d2;
    database->Search(p.query, 2, o.checks, &idx, &d2);
    return idx;
  };
  const std::vector<int> a = run(11), b = run(11), c = run(12);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);  // a different seed builds other trees (and visits other leaves)
}

TEST(Matching, OptionsAndInputAreChecked) {
  MatchingOptions o;
  std::string why;
  EXPECT_TRUE(o.Check(&why));
  o.mutual_checks = -1;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_THROW(DescriptorIndex(cv::Mat(3, 64, CV_32F), DescriptorIndex::Kind::kExact, 1, 0), std::exception);
  const auto empty = DescriptorIndex::ForDatabase(cv::Mat(0, 128, CV_32F), MatchingOptions{});
  const auto query = DescriptorIndex::ForQuery(cv::Mat::ones(4, 128, CV_32F) / std::sqrt(128.f), MatchingOptions{});
  EXPECT_TRUE(MatchDescriptors(*query, *empty, MatchingOptions{}).empty());
}

}  // namespace
}  // namespace dnd
