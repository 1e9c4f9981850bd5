#include "depth/baselines/joint_bilateral_fill.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace dnd {

bool JointBilateralOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (!(radius_factor >= 1.0)) return fail("radius_factor must be >= 1");
  if (!(min_radius >= 1.0)) return fail("min_radius must be >= 1 pixel");
  if (!(sigma_colour > 0)) return fail("sigma_colour must be > 0");
  if (max_samples_per_pixel < 16) return fail("max_samples_per_pixel must be >= 16");
  return true;
}

namespace {

struct Sample {
  float u, v, depth;
  cv::Vec3b colour;
};

constexpr int kCell = 16;  // pixels per bucket side

}  // namespace

cv::Mat JointBilateralFill(const cv::Mat& sparse_depth, const cv::Mat& image,
                           const JointBilateralOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("JointBilateralOptions: " + why);
  if (sparse_depth.type() != CV_32FC1) throw InputError("JointBilateralFill: depth must be CV_32FC1");
  if (image.type() != CV_8UC3 || image.size() != sparse_depth.size())
    throw InputError("JointBilateralFill: image must be CV_8UC3 of the depth's size");
  const int width = sparse_depth.cols, height = sparse_depth.rows;
  cv::Mat dense(sparse_depth.size(), CV_32F, cv::Scalar(0));

  const int cells_x = (width + kCell - 1) / kCell, cells_y = (height + kCell - 1) / kCell;
  std::vector<std::vector<Sample>> buckets(cells_x * cells_y);
  int count = 0;
  for (int v = 0; v < height; ++v) {
    const float* d = sparse_depth.ptr<float>(v);
    for (int u = 0; u < width; ++u) {
      if (!(d[u] > 0)) continue;
      buckets[(v / kCell) * cells_x + u / kCell].push_back(
          {static_cast<float>(u), static_cast<float>(v), d[u], image.at<cv::Vec3b>(v, u)});
      ++count;
    }
  }
  if (count == 0) return dense;

  cv::Mat nearest_distance;
  cv::distanceTransform((sparse_depth <= 0) / 255, nearest_distance, cv::DIST_L2, cv::DIST_MASK_PRECISE);

  // Range weights by the summed absolute BGR difference (0..765).
  std::vector<double> range_weight(766);
  for (int i = 0; i < 766; ++i) {
    const double mean_diff = i / 3.0;
    range_weight[i] = std::exp(-mean_diff * mean_diff / (2 * options.sigma_colour * options.sigma_colour));
  }

  cv::parallel_for_(cv::Range(0, height), [&](const cv::Range& rows) {
    for (int v = rows.start; v < rows.end; ++v) {
      const float* d = sparse_depth.ptr<float>(v);
      const float* nn = nearest_distance.ptr<float>(v);
      const cv::Vec3b* guide = image.ptr<cv::Vec3b>(v);
      float* out = dense.ptr<float>(v);
      for (int u = 0; u < width; ++u) {
        if (options.keep_prior && d[u] > 0) {
          out[u] = d[u];
          continue;
        }
        const double radius = std::max(options.min_radius, options.radius_factor * nn[u] + 1.0);
        const double sigma_s = radius / 2.0;
        const double inv_two_sigma2 = 1.0 / (2 * sigma_s * sigma_s);
        const double radius2 = radius * radius;
        const int cx0 = std::max(0, static_cast<int>((u - radius) / kCell));
        const int cx1 = std::min(cells_x - 1, static_cast<int>((u + radius) / kCell));
        const int cy0 = std::max(0, static_cast<int>((v - radius) / kCell));
        const int cy1 = std::min(cells_y - 1, static_cast<int>((v + radius) / kCell));
        double sum = 0, weight = 0, spatial_sum = 0, spatial_weight = 0;
        const cv::Vec3b c = guide[u];
        // Inside large holes the support holds thousands of samples; a strided
        // subset (buckets are in raster order, so it stays spread out) keeps the
        // cost per pixel bounded without changing the weighted mean much.
        size_t in_range = 0;
        for (int cy = cy0; cy <= cy1; ++cy)
          for (int cx = cx0; cx <= cx1; ++cx) in_range += buckets[cy * cells_x + cx].size();
        auto accumulate = [&](size_t stride) {
          for (int cy = cy0; cy <= cy1; ++cy)
            for (int cx = cx0; cx <= cx1; ++cx) {
              const auto& bucket = buckets[cy * cells_x + cx];
              for (size_t k = (u + v) % stride; k < bucket.size(); k += stride) {
                const Sample& s = bucket[k];
                const double du = s.u - u, dv = s.v - v;
                const double dist2 = du * du + dv * dv;
                if (dist2 > radius2) continue;
                const double ws = std::exp(-dist2 * inv_two_sigma2);
                const int diff = std::abs(c[0] - s.colour[0]) + std::abs(c[1] - s.colour[1]) +
                                 std::abs(c[2] - s.colour[2]);
                const double w = ws * range_weight[diff];
                sum += w * s.depth, weight += w;
                spatial_sum += ws * s.depth, spatial_weight += ws;
              }
            }
        };
        const size_t stride = std::max<size_t>(1, in_range / options.max_samples_per_pixel);
        accumulate(stride);
        // The nearest sample is always within the radius; visit all when the subset missed.
        if (spatial_weight == 0 && stride > 1) accumulate(1);
        // Where no sample shares the pixel's colour, fall back to spatial weights.
        if (weight > 1e-6 * spatial_weight && weight > 0) out[u] = static_cast<float>(sum / weight);
        else if (spatial_weight > 0) out[u] = static_cast<float>(spatial_sum / spatial_weight);
      }
    }
  });
  return dense;
}

}  // namespace dnd
