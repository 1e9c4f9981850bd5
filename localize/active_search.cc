#include "localize/active_search.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

namespace dnd {

bool ActiveSearchOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) { if (why) *why = "active_search." + m; return false; };
  if (rounds < 0) return fail("rounds must be >= 0");
  if (!(radius_deg > 0 && radius_deg < 45)) return fail("radius_deg must be in (0, 45)");
  if (!(initial_radius_deg > 0 && initial_radius_deg < 45)) return fail("initial_radius_deg must be in (0, 45)");
  if (!(ratio > 0 && ratio <= 1)) return fail("ratio must be in (0, 1]");
  if (!(max_descriptor_distance > 0)) return fail("max_descriptor_distance must be > 0");
  if (!(max_distance_m > 0)) return fail("max_distance_m must be > 0");
  if (!(ransac_px > 0)) return fail("ransac_px must be > 0");
  if (skip_inliers < 0) return fail("skip_inliers must be >= 0");
  if (words < 0) return fail("words must be >= 0");
  if (!(min_alternative_inlier_fraction >= 0 && min_alternative_inlier_fraction <= 1)) {
    return fail("min_alternative_inlier_fraction must be in [0, 1]");
  }
  return true;
}

namespace {

// A unit RootSIFT row; Eigen vectorises the fixed-size distance (a plain float
// loop is not, without -ffast-math).
using Descriptor128 = Eigen::Map<const Eigen::Matrix<float, 128, 1>>;

// A 256-bit set of visual words, hashed (word mod 256): a keypoint and a point
// share no word when their sets do not meet, which rules out almost every pair
// within the radius with four ANDs instead of a walk over the point's observations.
struct WordSet {
  uint64_t bits[4] = {0, 0, 0, 0};
  void Add(int word) { bits[(word >> 6) & 3] |= uint64_t{1} << (word & 63); }
  bool Meets(const WordSet& other) const {
    return ((bits[0] & other.bits[0]) | (bits[1] & other.bits[1]) | (bits[2] & other.bits[2]) |
            (bits[3] & other.bits[3])) != 0;
  }
};

// The map points that project into the query, each once ("slots"), with the
// observations (image, indexed row) through which a keypoint may match it: slot
// s's are observations[first[s] .. first[s + 1]).
struct ProjectedPoints {
  std::vector<int32_t> point_id;
  std::vector<Eigen::Vector2d> pixel;
  std::vector<int> first;
  std::vector<std::pair<int, int>> observations;
  std::vector<WordSet> words;  // per slot, its observations' words (empty: no word filter)
};

// Normalised-coordinate box of the image (its border unprojected, with a margin
// for distortion): points outside it skip the (distorted) projection.
Eigen::Vector4d NormalisedBox(const Camera& camera) {
  double min_x = std::numeric_limits<double>::infinity(), max_x = -min_x, min_y = min_x, max_y = -min_x;
  for (int e = 0; e <= 8; ++e) {
    const double u = (camera.width - 1.0) * e / 8.0, v = (camera.height - 1.0) * e / 8.0;
    for (const Eigen::Vector2d& border : {Eigen::Vector2d(u, -0.5), Eigen::Vector2d(u, camera.height - 0.5),
                                          Eigen::Vector2d(-0.5, v), Eigen::Vector2d(camera.width - 0.5, v)}) {
      const Eigen::Vector3d n = camera.CamFromImg(border);
      min_x = std::min(min_x, n.x());
      max_x = std::max(max_x, n.x());
      min_y = std::min(min_y, n.y());
      max_y = std::max(max_y, n.y());
    }
  }
  const double margin_x = 0.2 * (max_x - min_x), margin_y = 0.2 * (max_y - min_y);
  return Eigen::Vector4d(min_x - margin_x, max_x + margin_x, min_y - margin_y, max_y + margin_y);
}

// Observations of the selected images' points that project into the image, in
// image order for determinism; each point projected once.
ProjectedPoints ProjectSelected(const MapBundle& map, const std::vector<DatabaseImageIndex>& database,
                                const std::vector<char>& selected, const Camera& camera, const Rigid3d& pose,
                                bool with_words) {
  const Eigen::Vector4d box = NormalisedBox(camera);
  constexpr int kUnseen = -1, kOutside = -2;
  std::vector<int> slot_of_point(map.points.size(), kUnseen);
  ProjectedPoints out;
  // Pass 1: the slots and each one's observation count; pass 2 fills them in
  // place, in the same image order.
  std::vector<int> count;
  for (size_t i = 0; i < map.images.size(); ++i) {
    if (!selected[i]) continue;
    for (const int32_t id : database[i].point_ids) {
      int& slot = slot_of_point[id];
      if (slot == kOutside) continue;
      if (slot == kUnseen) {
        const Eigen::Vector3d point_in_cam = pose * map.points[id].point_in_world.cast<double>();
        const double z = point_in_cam.z();
        if (z < 1e-3 || point_in_cam.x() < box[0] * z || point_in_cam.x() > box[1] * z ||
            point_in_cam.y() < box[2] * z || point_in_cam.y() > box[3] * z) {
          slot = kOutside;
          continue;
        }
        const Eigen::Vector2d uv = camera.ImgFromCam(point_in_cam);
        if (!(uv.x() >= -0.5 && uv.y() >= -0.5 && uv.x() < camera.width - 0.5 && uv.y() < camera.height - 0.5)) {
          slot = kOutside;
          continue;
        }
        slot = static_cast<int>(out.point_id.size());
        out.point_id.push_back(id);
        out.pixel.push_back(uv);
        count.push_back(0);
      }
      ++count[slot];
    }
  }
  const size_t slots = out.point_id.size();
  out.first.assign(slots + 1, 0);
  for (size_t s = 0; s < slots; ++s) out.first[s + 1] = out.first[s] + count[s];
  out.observations.resize(out.first[slots]);
  if (with_words) out.words.resize(slots);
  std::vector<int> next(out.first.begin(), out.first.end() - 1);
  for (size_t i = 0; i < map.images.size(); ++i) {
    if (!selected[i]) continue;
    const DatabaseImageIndex& entry = database[i];
    for (size_t k = 0; k < entry.point_ids.size(); ++k) {
      const int slot = slot_of_point[entry.point_ids[k]];
      if (slot < 0) continue;
      out.observations[next[slot]++] = {static_cast<int>(i), static_cast<int>(k)};
      if (with_words) out.words[slot].Add(entry.words[k]);
    }
  }
  return out;
}

// Each keypoint's nearest projected point within the radius (by the closest of its
// observations' descriptors) and the squared distances of the nearest and second
// nearest, found for all keypoints at once.
struct NearestPoints {
  std::vector<int> slot;
  std::vector<float> d2, second_d2;
};

NearestPoints SearchKeypoints(const ActiveSearchQuery& query, const std::vector<DatabaseImageIndex>& database,
                              const ProjectedPoints& projected, double radius, bool parallel) {
  const Features& features = *query.features;
  const Camera& camera = *query.camera;
  // A grid of radius-sized cells over the projections, the slots stored cell by
  // cell (ascending within a cell, as the search visits them).
  const int cols = std::max(1, static_cast<int>(std::ceil(camera.width / radius)));
  const int rows = std::max(1, static_cast<int>(std::ceil(camera.height / radius)));
  const size_t num_slots = projected.point_id.size();
  std::vector<int> cell_of(num_slots);
  std::vector<int> cell_first(static_cast<size_t>(cols) * rows + 1, 0);
  for (size_t s = 0; s < num_slots; ++s) {
    const Eigen::Vector2d& uv = projected.pixel[s];
    const int cx = std::clamp(static_cast<int>((uv.x() + 0.5) / radius), 0, cols - 1);
    const int cy = std::clamp(static_cast<int>((uv.y() + 0.5) / radius), 0, rows - 1);
    cell_of[s] = cy * cols + cx;
    ++cell_first[cell_of[s] + 1];
  }
  for (size_t c = 1; c < cell_first.size(); ++c) cell_first[c] += cell_first[c - 1];
  std::vector<int> cell_slots(num_slots);
  {
    std::vector<int> next(cell_first.begin(), cell_first.end() - 1);
    for (size_t s = 0; s < num_slots; ++s) cell_slots[next[cell_of[s]]++] = static_cast<int>(s);
  }
  const double r2 = radius * radius;
  // A keypoint meets only the observations whose visual word is among its nearest
  // (Sattler et al.'s vocabulary-based search): a true match shares one almost
  // always, and ~1 % of the pairs within the radius remain to compare.
  const std::vector<int>& query_words = *query.words;
  const int words_per_keypoint =
      features.keypoints.empty() ? 0 : static_cast<int>(query_words.size() / features.keypoints.size());
  const bool by_words = words_per_keypoint > 0;
  const int num_keypoints = static_cast<int>(features.keypoints.size());
  NearestPoints nearest{std::vector<int>(num_keypoints, -1), std::vector<float>(num_keypoints),
                        std::vector<float>(num_keypoints)};
  auto search_keypoint = [&](int q) {
    const cv::Point2f& pt = features.keypoints[q].pt;
    const Eigen::Vector2d at(pt.x, pt.y);
    const int cx = static_cast<int>((pt.x + 0.5) / radius);
    const int cy = static_cast<int>((pt.y + 0.5) / radius);
    const Descriptor128 fq(query.descriptors->ptr<float>(q));
    const int* own = query_words.data() + static_cast<size_t>(q) * words_per_keypoint;
    WordSet own_set;
    for (int w = 0; w < words_per_keypoint; ++w) own_set.Add(own[w]);
    int best = -1;
    float best_d2 = std::numeric_limits<float>::infinity();
    float second_d2 = std::numeric_limits<float>::infinity();
    for (int gy = std::max(0, cy - 1); gy <= std::min(rows - 1, cy + 1); ++gy) {
      for (int gx = std::max(0, cx - 1); gx <= std::min(cols - 1, cx + 1); ++gx) {
        const int cell = gy * cols + gx;
        for (int c = cell_first[cell]; c < cell_first[cell + 1]; ++c) {
          const int s = cell_slots[c];
          // A slot that shares no word has an infinite distance, which changes
          // neither the nearest nor the second nearest.
          if (by_words && !own_set.Meets(projected.words[s])) continue;
          if ((projected.pixel[s] - at).squaredNorm() > r2) continue;
          float d2 = std::numeric_limits<float>::infinity();
          for (int o = projected.first[s]; o < projected.first[s + 1]; ++o) {
            const auto& [image, row] = projected.observations[o];
            if (by_words &&
                std::find(own, own + words_per_keypoint, database[image].words[row]) == own + words_per_keypoint) {
              continue;
            }
            const Descriptor128 fd(database[image].index->descriptors().ptr<float>(row));
            d2 = std::min(d2, (fq - fd).squaredNorm());
          }
          if (d2 < best_d2) {
            second_d2 = best_d2;
            best_d2 = d2;
            best = s;
          } else if (d2 < second_d2) {
            second_d2 = d2;
          }
        }
      }
    }
    nearest.slot[q] = best;
    nearest.d2[q] = best_d2;
    nearest.second_d2[q] = second_d2;
  };
  if (parallel) {
    tbb::parallel_for(tbb::blocked_range<int>(0, num_keypoints, 64), [&](const tbb::blocked_range<int>& range) {
      for (int q = range.begin(); q < range.end(); ++q) search_keypoint(q);
    });
  } else {
    for (int q = 0; q < num_keypoints; ++q) search_keypoint(q);
  }
  return nearest;
}

}  // namespace

ActiveSearch::ActiveSearch(const MapBundle& map, const std::vector<DatabaseImageIndex>& database,
                           const ActiveSearchOptions& options, bool parallel)
    : map_(map), database_(database), options_(options), parallel_(parallel) {
  for (const MapImage& image : map_.images) image_centers_.push_back(CameraCenterInWorld(image.cam_from_world));
}

void ActiveSearch::Match(const ActiveSearchQuery& query, const Rigid3d& cam_from_world,
                         const std::vector<int>& retrieved, double radius_px, std::vector<Eigen::Vector2d>* pixels,
                         std::vector<Eigen::Vector3d>* points_in_world) const {
  // Candidates: the points of the retrieved images and of every database image
  // within max_distance_m, through all their observations. Selecting images by a
  // 5 m distance and a 60 deg optical-axis limit (or, per observation, by a
  // 60-90 deg view-angle limit) missed much of what a query sees from off the
  // mapping path; the matches of a small, far patch then fitted a pose 0.2-5 m off
  // (docs/localize.md).
  const Eigen::Vector3d center = CameraCenterInWorld(cam_from_world);
  std::vector<char> selected(map_.images.size(), 0);
  for (const int i : retrieved) selected[i] = 1;
  for (size_t i = 0; i < map_.images.size(); ++i) {
    if ((image_centers_[i] - center).norm() <= options_.max_distance_m) selected[i] = 1;
  }
  const bool with_words = query.words != nullptr && !query.words->empty();
  const ProjectedPoints projected =
      ProjectSelected(map_, database_, selected, *query.camera, cam_from_world, with_words);
  const NearestPoints nearest = SearchKeypoints(query, database_, projected, radius_px, parallel_);
  // Merged in keypoint order, so the result is that of one thread: each point keeps
  // the keypoint that passed the ratio test closest to it.
  const float ratio2 = static_cast<float>(options_.ratio * options_.ratio);
  const float max_d2 = static_cast<float>(options_.max_descriptor_distance * options_.max_descriptor_distance);
  struct Best {
    int keypoint = -1;
    float d2 = 0.f;
  };
  std::vector<Best> best_for_slot(projected.point_id.size());
  for (size_t q = 0; q < nearest.slot.size(); ++q) {
    const int best = nearest.slot[q];
    const float best_d2 = nearest.d2[q], second_d2 = nearest.second_d2[q];
    if (best < 0 || best_d2 > max_d2) continue;
    if (std::isfinite(second_d2) && best_d2 >= ratio2 * second_d2) continue;
    Best& b = best_for_slot[best];
    if (b.keypoint < 0 || best_d2 < b.d2) b = Best{static_cast<int>(q), best_d2};
  }
  for (size_t s = 0; s < projected.point_id.size(); ++s) {
    if (best_for_slot[s].keypoint < 0) continue;
    const cv::Point2f& pt = query.features->keypoints[best_for_slot[s].keypoint].pt;
    pixels->emplace_back(pt.x, pt.y);
    points_in_world->push_back(map_.points[projected.point_id[s]].point_in_world.cast<double>());
  }
}

}  // namespace dnd
