// The RANSAC template (core/ransac.h): a known line among gross outliers, under both
// support measures, the same seed giving the same report, and the sampler's draws
// fixed by the C++ standard's definition of std::mt19937_64.
#include "core/ransac.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/SVD>

namespace dnd {
namespace {

// Lines a x + b y + c = 0 with (a, b) unit, through 2 points; least squares on more.
class LineEstimator {
 public:
  using Model = Eigen::Vector3d;
  static constexpr int kMinSampleSize = 2;
  explicit LineEstimator(const std::vector<Eigen::Vector2d>& points) : points_(points) {}
  int NumData() const { return static_cast<int>(points_.size()); }
  void EstimateMinimal(const int* sample, std::vector<Model>* models) const {
    const Eigen::Vector2d& p = points_[sample[0]];
    const Eigen::Vector2d d = points_[sample[1]] - p;
    if (d.norm() < 1e-12) return;
    const Eigen::Vector2d n = Eigen::Vector2d(-d.y(), d.x()).normalized();
    models->emplace_back(n.x(), n.y(), -n.dot(p));
  }
  bool EstimateNonMinimal(const std::vector<int>& indices, Model* model) const {
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    for (int i : indices) mean += points_[i];
    mean /= static_cast<double>(indices.size());
    Eigen::Matrix2d scatter = Eigen::Matrix2d::Zero();
    for (int i : indices) scatter += (points_[i] - mean) * (points_[i] - mean).transpose();
    const Eigen::JacobiSVD<Eigen::Matrix2d> svd(scatter, Eigen::ComputeFullU);
    const Eigen::Vector2d n = svd.matrixU().col(1);
    *model = Eigen::Vector3d(n.x(), n.y(), -n.dot(mean));
    return true;
  }
  void SquaredResiduals(const Model& line, std::vector<double>* squared) const {
    squared->resize(points_.size());
    for (size_t i = 0; i < points_.size(); ++i) {
      const double r = line.head<2>().dot(points_[i]) + line[2];
      (*squared)[i] = r * r;
    }
  }
  bool Distinct(const Model& a, const Model& b) const { return std::abs(a.head<2>().dot(b.head<2>())) < 0.99; }

 private:
  const std::vector<Eigen::Vector2d>& points_;
};

// 120 points on y = 0.5 x + 1 with 1 cm noise, every third replaced by a point
// uniform over the 10 x 10 square: 40 gross outliers.
std::vector<Eigen::Vector2d> NoisyLine() {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> x(-5, 5);
  std::normal_distribution<double> noise(0, 0.01);
  std::vector<Eigen::Vector2d> points;
  for (int i = 0; i < 120; ++i) {
    const double u = x(rng);
    points.emplace_back(u, 0.5 * u + 1 + noise(rng));
    if (i % 3 == 0) points.back() = Eigen::Vector2d(x(rng), x(rng));
  }
  return points;
}

// The slope and intercept of a line a x + b y + c = 0.
Eigen::Vector2d SlopeIntercept(const Eigen::Vector3d& line) { return {-line[0] / line[1], -line[2] / line[1]}; }

template <typename Support>
RansacReport<Eigen::Vector3d> FitLine(const std::vector<Eigen::Vector2d>& points, uint64_t seed, int lo_steps) {
  RansacOptions options;
  options.max_error = 0.04;
  options.seed = seed;
  options.local_optimization_steps = lo_steps;
  const LineEstimator estimator(points);
  return LoRansac<LineEstimator, Support>(estimator, options).Estimate();
}

TEST(Ransac, RecoversAKnownLineAmongOutliers) {
  const std::vector<Eigen::Vector2d> points = NoisyLine();
  for (const auto& report : {FitLine<MsacSupport>(points, 0, 5), FitLine<InlierCountSupport>(points, 0, 0),
                             FitLine<MsacSupport>(points, 9, 5)}) {
    ASSERT_TRUE(report.success);
    const Eigen::Vector2d line = SlopeIntercept(report.model);
    // Within 2 and 3 cm (the plain RANSAC model is one minimal sample's line).
    EXPECT_NEAR(line[0], 0.5, 0.02);
    EXPECT_NEAR(line[1], 1.0, 0.03);
    // The 80 points of the line and few of the outliers (those within 4 cm of it).
    EXPECT_GE(report.num_inliers, 78);
    EXPECT_LE(report.num_inliers, 84);
    for (int i = 1; i < 120; i += 3) EXPECT_TRUE(report.inlier_mask[i]) << i;
    // Adaptive stopping: two thirds inliers need far fewer than the 10,000 samples allowed.
    EXPECT_LT(report.num_trials, 100);
  }
}

TEST(Ransac, TheSameSeedGivesTheSameReport) {
  const std::vector<Eigen::Vector2d> points = NoisyLine();
  const auto a = FitLine<MsacSupport>(points, 5, 5), b = FitLine<MsacSupport>(points, 5, 5);
  EXPECT_EQ(a.model, b.model);  // bit for bit
  EXPECT_EQ(a.inlier_mask, b.inlier_mask);
  EXPECT_EQ(a.num_trials, b.num_trials);
  EXPECT_EQ(a.score, b.score);
  // Without local optimisation the model is one minimal sample's: another seed draws
  // other samples.
  const auto c = FitLine<InlierCountSupport>(points, 5, 0), d = FitLine<InlierCountSupport>(points, 6, 0);
  EXPECT_NE(c.model, d.model);
}

TEST(Ransac, TooFewDataIsNoModel) {
  const std::vector<Eigen::Vector2d> one = {{0, 0}};
  EXPECT_FALSE(FitLine<MsacSupport>(one, 0, 5).success);
}

TEST(RansacSampler, DrawsAreTheStandardsMersenneTwisterReducedByModulo) {
  // C++11 [rand.predef]: the 10,000th output of a default-constructed std::mt19937_64
  // (seed 5489) is 9981545732273789042, on every standard library.
  RansacSampler sampler(5489);
  for (int i = 0; i < 9999; ++i) sampler.Draw(1000000007);
  EXPECT_EQ(sampler.Draw(1000000007), 402969408);  // 9981545732273789042 mod 1000000007
  // A sample has distinct indices within range.
  RansacSampler small(3);
  for (int trial = 0; trial < 100; ++trial) {
    int sample[4];
    small.Sample(5, 4, sample);
    for (int a = 0; a < 4; ++a) {
      EXPECT_GE(sample[a], 0);
      EXPECT_LT(sample[a], 5);
      for (int b = a + 1; b < 4; ++b) EXPECT_NE(sample[a], sample[b]);
    }
  }
}

TEST(RansacOptions, CheckNamesTheBadValue) {
  RansacOptions options;
  std::string why;
  EXPECT_TRUE(options.Check(&why));
  options.confidence = 1.0;
  EXPECT_FALSE(options.Check(&why));
  EXPECT_NE(why.find("confidence"), std::string::npos);
}

}  // namespace
}  // namespace dnd
