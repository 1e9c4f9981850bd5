#include "mapping/depth_lifting.h"

#include <algorithm>
#include <cmath>
#include <iterator>
#include <tuple>

#include <fmt/format.h>
#include <tbb/parallel_for.h>

#include "core/error.h"
#include "mapping/internal/union_find.h"

namespace dnd {
namespace {

// RootSIFT uint8 descriptors are the unit vector times 512 (clamped at 255), so a
// squared uint8 distance divided by 512^2 is the squared unit distance.
int DescriptorDistanceSq(const uint8_t* a, const uint8_t* b) {
  int s = 0;
  for (int k = 0; k < 128; ++k) {
    const int d = static_cast<int>(a[k]) - static_cast<int>(b[k]);
    s += d * d;
  }
  return s;
}

// Keypoints of a view bucketed in a grid of cell = match radius, for radius queries.
struct KeypointGrid {
  double cell = 8;
  int cols = 0, rows = 0;
  std::vector<std::vector<int>> cells;
  KeypointGrid(const std::vector<cv::KeyPoint>& kps, const std::vector<char>& valid, int width, int height,
               double radius)
      : cell(std::max(1.0, radius)) {
    cols = static_cast<int>(std::ceil(width / cell)) + 1;
    rows = static_cast<int>(std::ceil(height / cell)) + 1;
    cells.resize(static_cast<size_t>(cols) * rows);
    for (int i = 0; i < static_cast<int>(kps.size()); ++i) {
      if (!valid[i]) continue;
      const int cx = std::clamp(static_cast<int>(kps[i].pt.x / cell), 0, cols - 1);
      const int cy = std::clamp(static_cast<int>(kps[i].pt.y / cell), 0, rows - 1);
      cells[static_cast<size_t>(cy) * cols + cx].push_back(i);
    }
  }
  template <typename F>
  void ForNear(double x, double y, F&& f) const {
    const int cx = static_cast<int>(std::floor(x / cell)), cy = static_cast<int>(std::floor(y / cell));
    for (int yy = std::max(0, cy - 1); yy <= std::min(rows - 1, cy + 1); ++yy)
      for (int xx = std::max(0, cx - 1); xx <= std::min(cols - 1, cx + 1); ++xx)
        for (int i : cells[static_cast<size_t>(yy) * cols + xx]) f(i);
  }
};

// For each valid keypoint of `a`, the best keypoint of `b` (or -1): within the
// radius of a's projection into b, descriptor close, 3D point agreeing.
std::vector<int> GuidedBest(const DepthTrackView& a, const DepthTrackView& b, const KeypointGrid& grid_b,
                            const DepthLiftingOptions& o, std::vector<int>* best_distance = nullptr) {
  const auto& kps_a = *a.keypoints;
  std::vector<int> best(kps_a.size(), -1);
  if (best_distance) best_distance->assign(kps_a.size(), 0);
  const int max_desc = static_cast<int>(std::lround(o.max_descriptor_distance * o.max_descriptor_distance * 512 * 512));
  const double r2 = o.match_radius_px * o.match_radius_px;
  const Camera& cam_b = *b.camera;
  for (size_t i = 0; i < kps_a.size(); ++i) {
    if (!a.lifted->valid[i]) continue;
    const Eigen::Vector3d& p = a.lifted->points_in_world[i];
    const Eigen::Vector3d p_in_b = b.cam_from_world * p;
    if (p_in_b.z() <= 1e-3) continue;
    const Eigen::Vector2d uv = cam_b.ImgFromCam(p_in_b);
    if (uv.x() < -o.match_radius_px || uv.y() < -o.match_radius_px ||
        uv.x() > cam_b.width + o.match_radius_px || uv.y() > cam_b.height + o.match_radius_px)
      continue;
    const double tol = o.max_point_distance_rel * p_in_b.z() + o.max_point_distance_abs_m;
    const uint8_t* da = a.descriptors->ptr<uint8_t>(static_cast<int>(i));
    int best_j = -1, best_d = max_desc + 1;
    grid_b.ForNear(uv.x(), uv.y(), [&](int j) {
      const cv::Point2f& q = (*b.keypoints)[j].pt;
      const double dx = q.x - uv.x(), dy = q.y - uv.y();
      if (dx * dx + dy * dy > r2) return;
      if ((b.lifted->points_in_world[j] - p).norm() > tol) return;
      const int d = DescriptorDistanceSq(da, b.descriptors->ptr<uint8_t>(j));
      if (d < best_d) {
        best_d = d;
        best_j = j;
      }
    });
    best[i] = best_j;
    if (best_distance) (*best_distance)[i] = best_d;
  }
  return best;
}

}  // namespace

bool DepthLiftingOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(min_depth_m > 0 && max_depth_m > min_depth_m)) return fail("need 0 < min_depth_m < max_depth_m");
  if (edge_window_radius < 0) return fail("edge_window_radius must be >= 0");
  if (!(max_edge_jump > 0)) return fail("max_edge_jump must be > 0");
  if (!(match_radius_px > 0)) return fail("match_radius_px must be > 0");
  if (!(max_descriptor_distance > 0)) return fail("max_descriptor_distance must be > 0");
  if (!(max_point_distance_rel >= 0 && max_point_distance_abs_m >= 0)) return fail("3D tolerances must be >= 0");
  if (min_track_length < 1) return fail("min_track_length must be >= 1");
  return true;
}

LiftedKeypoints LiftKeypoints(const std::vector<cv::KeyPoint>& keypoints, const cv::Mat& image, const cv::Mat& depth,
                              const Camera& camera, const Rigid3d& cam_from_world,
                              const DepthLiftingOptions& options) {
  if (depth.empty() || depth.type() != CV_32FC1) throw InputError("LiftKeypoints: depth must be a CV_32FC1 map");
  const size_t n = keypoints.size();
  LiftedKeypoints out;
  out.points_in_world.assign(n, Eigen::Vector3d::Zero());
  out.depths.assign(n, 0.f);
  out.colors.assign(n, Eigen::Matrix<uint8_t, 3, 1>::Zero());
  out.valid.assign(n, 0);
  const double sx = static_cast<double>(depth.cols) / camera.width;
  const double sy = static_cast<double>(depth.rows) / camera.height;
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  const int r = options.edge_window_radius;
  for (size_t i = 0; i < n; ++i) {
    const cv::Point2f& pt = keypoints[i].pt;
    if (!image.empty()) {
      const int ix = std::clamp(static_cast<int>(std::lround(pt.x)), 0, image.cols - 1);
      const int iy = std::clamp(static_cast<int>(std::lround(pt.y)), 0, image.rows - 1);
      if (image.channels() == 3) {
        const cv::Vec3b bgr = image.at<cv::Vec3b>(iy, ix);
        out.colors[i] << bgr[2], bgr[1], bgr[0];
      } else {
        const uint8_t g = image.at<uint8_t>(iy, ix);
        out.colors[i] << g, g, g;
      }
    }
    // Depth pixel centres follow the same convention, so scale about the half-pixel.
    const int dx = static_cast<int>(std::lround((pt.x + 0.5) * sx - 0.5));
    const int dy = static_cast<int>(std::lround((pt.y + 0.5) * sy - 0.5));
    if (dx < 0 || dy < 0 || dx >= depth.cols || dy >= depth.rows) {
      ++out.num_no_depth;
      continue;
    }
    const float z = depth.at<float>(dy, dx);
    if (!(z >= options.min_depth_m && z <= options.max_depth_m)) {
      ++out.num_no_depth;
      continue;
    }
    bool edge = false;
    for (int yy = dy - r; yy <= dy + r && !edge; ++yy)
      for (int xx = dx - r; xx <= dx + r && !edge; ++xx) {
        if (xx < 0 || yy < 0 || xx >= depth.cols || yy >= depth.rows) {
          edge = true;
          break;
        }
        const float zz = depth.at<float>(yy, xx);
        if (!(zz > 0) || std::abs(zz - z) > options.max_edge_jump * z) edge = true;
      }
    if (edge) {
      ++out.num_on_edge;
      continue;
    }
    const Eigen::Vector3d ray = camera.CamFromImg(Eigen::Vector2d(pt.x, pt.y));
    out.points_in_world[i] = world_from_cam * (ray * static_cast<double>(z));
    out.depths[i] = z;
    out.valid[i] = 1;
  }
  return out;
}

namespace {

// Each view's first node: node offset[v] + i is keypoint i of view v. Throws
// InternalError for an incomplete view.
std::vector<int> NodeOffsets(const std::vector<DepthTrackView>& views) {
  const int nv = static_cast<int>(views.size());
  std::vector<int> offset(nv + 1, 0);
  for (int v = 0; v < nv; ++v) {
    const DepthTrackView& view = views[v];
    if (!view.camera || !view.keypoints || !view.descriptors || !view.lifted)
      throw InternalError("MergeDepthTracks: incomplete view");
    if (view.lifted->valid.size() != view.keypoints->size() ||
        view.descriptors->rows != static_cast<int>(view.keypoints->size()))
      throw InternalError("MergeDepthTracks: keypoints, descriptors and lifted points differ in size");
    offset[v + 1] = offset[v] + static_cast<int>(view.keypoints->size());
  }
  return offset;
}

struct NodeMatch {
  int distance;  // squared uint8 descriptor distance
  int node_a, node_b;
  bool operator<(const NodeMatch& o) const {
    return std::tie(distance, node_a, node_b) < std::tie(o.distance, o.node_a, o.node_b);
  }
};

// Mutual best guided matches per pair, computed in parallel, joined in pair order,
// then sorted best first.
std::vector<NodeMatch> MutualMatches(const std::vector<DepthTrackView>& views,
                                     const std::vector<std::pair<int, int>>& pairs, const std::vector<int>& offset,
                                     const DepthLiftingOptions& options) {
  const int nv = static_cast<int>(views.size());
  std::vector<KeypointGrid> grids;
  grids.reserve(nv);
  for (const DepthTrackView& view : views)
    grids.emplace_back(*view.keypoints, view.lifted->valid, view.camera->width, view.camera->height,
                       options.match_radius_px);
  std::vector<std::vector<NodeMatch>> pair_matches(pairs.size());
  tbb::parallel_for(size_t{0}, pairs.size(), [&](size_t k) {
    const auto [a, b] = pairs[k];
    if (a < 0 || b < 0 || a >= nv || b >= nv || a == b) return;
    std::vector<int> dist;
    const std::vector<int> ab = GuidedBest(views[a], views[b], grids[b], options, &dist);
    const std::vector<int> ba = GuidedBest(views[b], views[a], grids[a], options);
    for (size_t i = 0; i < ab.size(); ++i)
      if (ab[i] >= 0 && ba[ab[i]] == static_cast<int>(i))
        pair_matches[k].push_back({dist[i], offset[a] + static_cast<int>(i), offset[b] + ab[i]});
  });
  std::vector<NodeMatch> matches;
  for (auto& m : pair_matches) matches.insert(matches.end(), m.begin(), m.end());
  std::sort(matches.begin(), matches.end());
  return matches;
}

// Tracks grow by joining mutual matches, best descriptor distance first, but only
// when the two tracks come from disjoint views and their mean points agree:
// plain union-find would chain (A~B, B~C) into components whose ends disagree.
// Counts the joins and the refusals in `result`.
internal::UnionFind JoinTracks(const std::vector<DepthTrackView>& views, const std::vector<int>& offset,
                               const std::vector<NodeMatch>& matches, const DepthLiftingOptions& options,
                               DepthTracksResult* result) {
  const int nv = static_cast<int>(views.size());
  std::vector<int> view_of(offset[nv]);
  for (int v = 0; v < nv; ++v)
    for (int i = offset[v]; i < offset[v + 1]; ++i) view_of[i] = v;
  auto lifted_point = [&](int node) -> const Eigen::Vector3d& {
    return views[view_of[node]].lifted->points_in_world[node - offset[view_of[node]]];
  };
  auto lifted_depth = [&](int node) {
    return static_cast<double>(views[view_of[node]].lifted->depths[node - offset[view_of[node]]]);
  };
  internal::UnionFind uf(offset[nv]);
  std::vector<Eigen::Vector3d> sum(offset[nv]);
  std::vector<int> count(offset[nv], 1);
  std::vector<std::vector<int>> track_views(offset[nv]);
  for (int n = 0; n < offset[nv]; ++n) {
    sum[n] = lifted_point(n);
    track_views[n] = {view_of[n]};
  }
  for (const NodeMatch& m : matches) {
    int ra = static_cast<int>(uf.Find(m.node_a)), rb = static_cast<int>(uf.Find(m.node_b));
    if (ra == rb) continue;
    const std::vector<int>& va = track_views[ra];
    const std::vector<int>& vb = track_views[rb];
    bool shared = false;
    for (size_t i = 0, j = 0; i < va.size() && j < vb.size();) {
      if (va[i] == vb[j]) {
        shared = true;
        break;
      }
      va[i] < vb[j] ? ++i : ++j;
    }
    const double tol = options.max_point_distance_rel * std::min(lifted_depth(m.node_a), lifted_depth(m.node_b)) +
                       options.max_point_distance_abs_m;
    if (shared || (sum[ra] / count[ra] - sum[rb] / count[rb]).norm() > tol) {
      ++result->split_observations;
      continue;
    }
    uf.Join(ra, rb);
    const int root = static_cast<int>(uf.Find(ra)), other = root == ra ? rb : ra;
    sum[root] += sum[other];
    count[root] += count[other];
    std::vector<int> merged;
    std::merge(va.begin(), va.end(), vb.begin(), vb.end(), std::back_inserter(merged));
    track_views[root] = std::move(merged);
    std::vector<int>().swap(track_views[other]);
    ++result->matches;
  }
  return uf;
}

// The lifted keypoints of each track as (view, keypoint), tracks in order of their
// smallest node: deterministic point ids.
std::vector<std::vector<std::pair<int, int>>> CollectTracks(const std::vector<DepthTrackView>& views,
                                                            const std::vector<int>& offset, internal::UnionFind* uf,
                                                            DepthTracksResult* result) {
  const int nv = static_cast<int>(views.size());
  std::vector<int> track_of_root(offset[nv], -1);
  std::vector<std::vector<std::pair<int, int>>> clean;
  for (int v = 0; v < nv; ++v)
    for (int i = 0; i < offset[v + 1] - offset[v]; ++i) {
      if (!views[v].lifted->valid[i]) continue;
      ++result->lifted_keypoints;
      const int root = static_cast<int>(uf->Find(offset[v] + i));
      if (track_of_root[root] < 0) {
        track_of_root[root] = static_cast<int>(clean.size());
        clean.emplace_back();
      }
      clean[track_of_root[root]].push_back({v, i});
    }
  return clean;
}

// A map point per track of at least options.min_track_length: the mean of its
// lifted points and colours, its mean reprojection error; the keypoints' ids.
void MakePoints(const std::vector<DepthTrackView>& views, const std::vector<std::vector<std::pair<int, int>>>& clean,
                const DepthLiftingOptions& options, DepthTracksResult* result) {
  const int nv = static_cast<int>(views.size());
  result->point_ids.resize(nv);
  for (int v = 0; v < nv; ++v) result->point_ids[v].assign(views[v].keypoints->size(), -1);
  for (const auto& track : clean) {
    if (static_cast<int>(track.size()) < options.min_track_length) {
      ++result->dropped_short_tracks;
      continue;
    }
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Vector3d color = Eigen::Vector3d::Zero();
    for (const auto& [v, i] : track) {
      sum += views[v].lifted->points_in_world[i];
      color += views[v].lifted->colors[i].cast<double>();
    }
    const Eigen::Vector3d point = sum / static_cast<double>(track.size());
    double err = 0;
    for (const auto& [v, i] : track) {
      const Eigen::Vector3d pc = views[v].cam_from_world * point;
      const cv::Point2f& kp = (*views[v].keypoints)[i].pt;
      err += pc.z() > 0 ? (views[v].camera->ImgFromCam(pc) - Eigen::Vector2d(kp.x, kp.y)).norm() : 0.0;
    }
    MapPoint mp;
    mp.point_in_world = point.cast<float>();
    mp.color = (color / static_cast<double>(track.size())).array().round().cast<uint8_t>();
    mp.error = static_cast<float>(err / track.size());
    mp.track_length = static_cast<uint32_t>(track.size());
    const int32_t id = static_cast<int32_t>(result->points.size());
    result->points.push_back(mp);
    for (const auto& [v, i] : track) result->point_ids[v][i] = id;
  }
}

}  // namespace

DepthTracksResult MergeDepthTracks(const std::vector<DepthTrackView>& views,
                                   const std::vector<std::pair<int, int>>& pairs, const DepthLiftingOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("depth lifting options: " + why);
  const std::vector<int> offset = NodeOffsets(views);
  const std::vector<NodeMatch> matches = MutualMatches(views, pairs, offset, options);
  DepthTracksResult result;
  internal::UnionFind uf = JoinTracks(views, offset, matches, options, &result);
  const std::vector<std::vector<std::pair<int, int>>> clean = CollectTracks(views, offset, &uf, &result);
  MakePoints(views, clean, options, &result);
  return result;
}

}  // namespace dnd
