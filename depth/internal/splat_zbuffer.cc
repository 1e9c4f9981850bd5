#include "depth/internal/splat_zbuffer.h"

#include <algorithm>
#include <cstring>
#include <limits>
#include <vector>

#include <opencv2/imgproc.hpp>

namespace dnd::internal {
namespace {

// The nearest of (depth, candidate) pairs, ties to the earlier candidate: what a
// z-buffer that draws candidates in order and keeps strictly nearer ones ends with.
// Packed into one integer whose order is that one (a positive float's bits order
// as the float does), so that the minimum is one comparison without branches.
using Nearest = uint64_t;
constexpr Nearest kNoPoint = ~Nearest{0};
inline Nearest PackNearest(float depth, int candidate) {
  uint32_t bits;
  std::memcpy(&bits, &depth, sizeof bits);
  return (static_cast<Nearest>(bits) << 32) | static_cast<uint32_t>(candidate);
}
inline float NearestDepth(Nearest nearest) {
  const uint32_t bits = static_cast<uint32_t>(nearest >> 32);
  float depth;
  std::memcpy(&depth, &bits, sizeof depth);
  return depth;
}

}  // namespace

// The z-buffer of the drawn points (nearest wins; `winner` holds the candidate); over
// every point in view (hidden ones too, as occluders) the nearest depth in each
// pixel's see-through window; and the footprint occlusion (see ReprojectOptions)
// of the points that are not discs: points are binned by footprint size into
// power-of-two levels, and per level a min filter of that size spreads each point's
// depth over its footprint, so the cost does not grow with the number of points.
// (A square footprint on a surface seen at a grazing angle hides that surface's own
// farther points: flat patches are discs instead.)
// A splat is the minimum over a square, so each candidate writes its own pixel only
// (in an image padded by the splat radius) and the squares are min filters over
// those pixels: the same values as drawing every splat, at a fraction of the writes.
void SplatAndOcclude(const QueryView& view, const Candidates& candidates, const DiscTest& is_disc, cv::Mat* zbuffer,
                     cv::Mat* winner, cv::Mat* local_min) {
  const ReprojectOptions& options = *view.options;
  const int width = view.camera->width, height = view.camera->height;
  const int r = options.splat_radius;
  const float kNone = std::numeric_limits<float>::max();
  std::vector<Nearest> drawn((height + 2 * r) * static_cast<size_t>(width + 2 * r), kNoPoint);
  cv::Mat all_min(height + 2 * r, width + 2 * r, CV_32F, cv::Scalar(kNone));  // drawn and hidden
  std::vector<int> level_radius;
  if (options.occlusion_footprint > 0)
    for (int radius = 1; radius <= options.max_footprint_px; radius *= 2) level_radius.push_back(radius);
  // Each footprint's level (-1: none), and an image only for the levels some point
  // falls in: an empty level would spread nothing, and 5 images of 640x480 to fill
  // cost more than the points they hold.
  auto footprint_level = [&](size_t c) {
    const Projected& p = candidates.projected[c];
    if (level_radius.empty() || candidates.keep[c] == kOut || p.u < 0 || p.v < 0 || p.u >= width ||
        p.v >= height || is_disc(candidates, static_cast<int>(c)))
      return -1;
    const double footprint = view.focal * options.occlusion_footprint / p.depth;
    int level = 0;
    while (level + 1 < static_cast<int>(level_radius.size()) && level_radius[level + 1] <= footprint) ++level;
    return level;
  };
  std::vector<int8_t> point_level(candidates.projected.size());
  std::vector<char> level_used(level_radius.size(), 0);
  for (size_t c = 0; c < candidates.projected.size(); ++c) {
    point_level[c] = static_cast<int8_t>(footprint_level(c));
    if (point_level[c] >= 0) level_used[point_level[c]] = 1;
  }
  std::vector<cv::Mat> levels(level_radius.size());
  for (size_t l = 0; l < levels.size(); ++l)
    if (level_used[l]) levels[l] = cv::Mat(height, width, CV_32F, cv::Scalar(kNone));
  const int padded_width = width + 2 * r, padded_height = height + 2 * r;
  // Each band of (padded) rows is written by one task that reads every candidate in
  // order: the same minima and ties as one pass over them.
  const int bands = std::clamp(cv::getNumThreads(), 1, 8);
  cv::parallel_for_(cv::Range(0, bands), [&](const cv::Range& range) {
    for (int band = range.start; band < range.end; ++band) {
      const int row_begin = padded_height * band / bands, row_end = padded_height * (band + 1) / bands;
      for (size_t c = 0; c < candidates.projected.size(); ++c) {
        if (candidates.keep[c] == kOut) continue;
        const Projected& p = candidates.projected[c];  // Project keeps u in [-r, width + r), v likewise
        if (p.v + r < row_begin || p.v + r >= row_end) continue;
        float& nearest = all_min.at<float>(p.v + r, p.u + r);
        nearest = std::min(nearest, p.depth);
        Nearest& pixel = drawn[(p.v + r) * static_cast<size_t>(padded_width) + p.u + r];
        if (candidates.keep[c] == kDrawn) pixel = std::min(pixel, PackNearest(p.depth, static_cast<int>(c)));
        if (point_level[c] < 0) continue;
        float& z = levels[point_level[c]].at<float>(p.v, p.u);
        z = std::min(z, p.depth);
      }
    }
  });
  // The splat squares: rows, then columns (the minimum is separable), a few output
  // rows at a time, so that the row minima stay in cache instead of filling an
  // image-sized buffer.
  *zbuffer = cv::Mat(height, width, CV_32F, cv::Scalar(0));
  *winner = cv::Mat(height, width, CV_32S, cv::Scalar(-1));
  constexpr int kChunkRows = 16;
  cv::parallel_for_(cv::Range(0, (height + kChunkRows - 1) / kChunkRows), [&](const cv::Range& range) {
    std::vector<Nearest> rows((kChunkRows + 2 * r) * static_cast<size_t>(width));
    for (int chunk = range.start; chunk < range.end; ++chunk) {
      const int v0 = chunk * kChunkRows, v1 = std::min(height, v0 + kChunkRows);
      // Padded rows v0 .. v1 + 2r - 1 feed output rows v0 .. v1 - 1.
      for (int y = v0; y < v1 + 2 * r; ++y) {
        const Nearest* in = drawn.data() + y * static_cast<size_t>(padded_width);
        Nearest* out = rows.data() + (y - v0) * static_cast<size_t>(width);
        for (int u = 0; u < width; ++u) {
          Nearest best = kNoPoint;
          for (int k = 0; k <= 2 * r; ++k) best = std::min(best, in[u + k]);
          out[u] = best;
        }
      }
      for (int v = v0; v < v1; ++v) {
        float* z_row = zbuffer->ptr<float>(v);
        int* id_row = winner->ptr<int>(v);
        for (int u = 0; u < width; ++u) {
          Nearest best = kNoPoint;
          for (int k = 0; k <= 2 * r; ++k) best = std::min(best, rows[(v - v0 + k) * static_cast<size_t>(width) + u]);
          if (best == kNoPoint) continue;
          z_row[u] = NearestDepth(best);
          id_row[u] = static_cast<int>(static_cast<uint32_t>(best));
        }
      }
    }
  });
  // See-through test: with a sparse cloud the front surface does not cover its
  // pixels, so points of the surfaces behind it show through the gaps. A point much
  // farther than the nearest depth in its neighbourhood (the splats' nearest depths
  // over the window) is such a point.
  cv::Mat splats;
  cv::erode(all_min, splats, cv::getStructuringElement(cv::MORPH_RECT, {2 * r + 1, 2 * r + 1}));
  const int window = options.see_through_window | 1;  // odd
  cv::erode(splats(cv::Rect(r, r, width, height)), *local_min,
            cv::getStructuringElement(cv::MORPH_RECT, {window, window}));
  // Each level spread by its radius, as a cascade from the largest: square min
  // filters compose (radii add, also at the image's border), so level l gets its
  // radius from the steps below it, and the filters cost the largest radius once
  // instead of the sum of them all. Minima are exact: the same values.
  auto erode = [](const cv::Mat& in, int radius, cv::Mat* out) {
    cv::erode(in, *out, cv::getStructuringElement(cv::MORPH_RECT, {2 * radius + 1, 2 * radius + 1}));
  };
  // Levels without points are skipped: their steps add to the next one's.
  std::vector<int> used;
  for (size_t l = 0; l < levels.size(); ++l)
    if (level_used[l]) used.push_back(static_cast<int>(l));
  if (!used.empty()) {
    cv::Mat cascade = levels[used.back()], spread;
    for (int k = static_cast<int>(used.size()) - 2; k >= 0; --k) {
      erode(cascade, level_radius[used[k + 1]] - level_radius[used[k]], &spread);
      cv::min(levels[used[k]], spread, cascade);
    }
    erode(cascade, level_radius[used[0]], &spread);
    cv::min(*local_min, spread, *local_min);
  }
}

// The prior's images: the z-buffer's winners that pass the see-through test.
void WritePrior(const MapBundle& map, const Candidates& candidates, const cv::Mat& zbuffer, const cv::Mat& winner,
                const cv::Mat& local_min, double see_through_ratio, SparsePrior* prior) {
  const int width = zbuffer.cols, height = zbuffer.rows;
  const int num_sparse = static_cast<int>(map.points.size());
  prior->depth = cv::Mat(height, width, CV_32F, cv::Scalar(0));
  prior->mask = cv::Mat(height, width, CV_8U, cv::Scalar(0));
  prior->color = cv::Mat(height, width, CV_8UC3, cv::Scalar(0, 0, 0));
  prior->point_id = cv::Mat(height, width, CV_32S, cv::Scalar(-1));
  const float ratio = static_cast<float>(1.0 + see_through_ratio);
  cv::parallel_for_(cv::Range(0, height), [&](const cv::Range& range) {
    for (int v = range.start; v < range.end; ++v) {
      const float* z_row = zbuffer.ptr<float>(v);
      const float* min_row = local_min.ptr<float>(v);
      const int* id_row = winner.ptr<int>(v);
      float* depth_row = prior->depth.ptr<float>(v);
      uint8_t* mask_row = prior->mask.ptr<uint8_t>(v);
      cv::Vec3b* color_row = prior->color.ptr<cv::Vec3b>(v);
      int* point_row = prior->point_id.ptr<int>(v);
      // The cost is the random reads in the candidates and the map (cache misses):
      // a row's winners are looked up in passes that first prefetch them all, once per
      // run of pixels the same point won.
      std::vector<int> runs;  // the first pixel of each run of one winner
      for (int u = 0; u < width; ++u) {
        const float z = z_row[u];
        if (z == 0.f || z > ratio * min_row[u]) continue;
        if (runs.empty() || id_row[u] != id_row[runs.back()]) {
          runs.push_back(u);
          __builtin_prefetch(&candidates.projected[id_row[u]]);
        }
        depth_row[u] = z;
        mask_row[u] = 255;
      }
      std::vector<int> index(runs.size());
      for (size_t k = 0; k < runs.size(); ++k) {
        index[k] = candidates.projected[id_row[runs[k]]].index;
        if (index[k] >= num_sparse) __builtin_prefetch(&map.dense[index[k] - num_sparse].color);
      }
      for (size_t k = 0; k < runs.size(); ++k) {
        const auto& rgb = index[k] < num_sparse ? map.points[index[k]].color : map.dense[index[k] - num_sparse].color;
        const cv::Vec3b color(rgb[2], rgb[1], rgb[0]);
        const int point = index[k] < num_sparse ? index[k] : -2;
        // Up to the next run, every pixel of the prior is this point's.
        const int end = k + 1 < runs.size() ? runs[k + 1] : width;
        for (int u = runs[k]; u < end; ++u)
          if (mask_row[u]) color_row[u] = color, point_row[u] = point;
      }
    }
  });
  std::vector<uint8_t> survived(candidates.projected.size(), 0);
  for (int v = 0; v < height; ++v) {
    const uint8_t* mask_row = prior->mask.ptr<uint8_t>(v);
    const int* id_row = winner.ptr<int>(v);
    for (int u = 0; u < width; ++u)
      if (mask_row[u]) survived[id_row[u]] = 1;
  }
  prior->num_points = static_cast<int>(std::count(survived.begin(), survived.end(), 1));
}

}  // namespace dnd::internal
