#include "depth/reproject_map.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <utility>

#include <flann/flann.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/plane3d.h"
#include "core/timer.h"
#include "depth/internal/pixel_projection.h"

namespace dnd {

bool ReprojectOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (splat_radius < 0 || splat_radius > 10) return fail("splat_radius must be in [0, 10] pixels");
  if (!(see_through_ratio > 0)) return fail("see_through_ratio must be > 0");
  if (see_through_window < 1) return fail("see_through_window must be >= 1 pixel");
  if (!(occlusion_footprint >= 0)) return fail("occlusion_footprint must be >= 0 m");
  if (max_footprint_px < 1 || max_footprint_px > 64) return fail("max_footprint_px must be in [1, 64]");
  if (!(min_elevation_deg > -90 && min_elevation_deg < 90))
    return fail("min_elevation_deg must be in (-90, 90)");
  if (!(max_view_angle_deg > 0 && max_view_angle_deg <= 180))
    return fail("max_view_angle_deg must be in (0, 180]");
  if (!(max_distance_ratio >= 1)) return fail("max_distance_ratio must be >= 1");
  if (!(disc_spacing_factor >= 0)) return fail("disc_spacing_factor must be >= 0");
  if (max_disc_px < 1 || max_disc_px > 256) return fail("max_disc_px must be in [1, 256]");
  if (!(lod_points_per_px >= 0)) return fail("lod_points_per_px must be >= 0");
  if (!(min_depth > 0) || !(max_depth > min_depth))
    return fail("depth range must satisfy 0 < min_depth < max_depth");
  return true;
}

namespace {

// Tangent planes from the k nearest map points within a radius: sparse maps sample
// a surface every few centimetres to decimetres, so 10 neighbours within 0.5 m
// span a patch without reaching across a room. A patch is flat when its smallest
// PCA eigenvalue is below kMaxFlatness x the middle one (thickness under ~30 % of
// its width).
constexpr int kNormalNeighbours = 10;
constexpr int kMinNormalNeighbours = 6;
constexpr float kNormalRadius = 0.5f;  // metres
constexpr double kMaxFlatness = 0.1;
constexpr int kSpacingNeighbour = 4;  // index in the k-NN list, 0 = the point itself

// Free-space carving: a database image that observed a point Y along a ray also
// saw that the ray is empty in front of Y. A map point X that projects into the
// cell of Y's keypoint clearly in front of Y (by kSeenThroughRatio) was seen
// through; seen through by kMinSeenThrough images, X is not solid: a person who
// walked by during the recording, or a lifting error. Cells of kCarveCell pixels
// keep the nearest observed depth, so a cell across an edge that holds any
// foreground keypoint does not carve the foreground; needing two images keeps a
// single cell of background beside an edge from doing it.
constexpr int kCarveCell = 8;  // pixels
constexpr double kSeenThroughRatio = 0.1;
constexpr int kMinSeenThrough = 2;

// Bounds of the normalised image plane that the image covers, with a margin. High
// order distortion polynomials (FULL_OPENCV's rational model) fold back outside
// the calibrated field of view, so a point far outside it can land inside the
// image; comparing its undistorted coordinates against the field of view first
// keeps such points out.
struct FieldOfView {
  double x_min, x_max, y_min, y_max;
};

FieldOfView ComputeFieldOfView(const Camera& camera) {
  FieldOfView fov{std::numeric_limits<double>::max(), std::numeric_limits<double>::lowest(),
                  std::numeric_limits<double>::max(), std::numeric_limits<double>::lowest()};
  const int steps = 32;
  const double w = camera.width - 1, h = camera.height - 1;
  for (int i = 0; i <= steps; ++i) {
    const double s = static_cast<double>(i) / steps;
    const Eigen::Vector2d border[4] = {{s * w, 0.0}, {s * w, h}, {0.0, s * h}, {w, s * h}};
    for (const auto& pixel : border) {
      const Eigen::Vector3d ray = camera.CamFromImg(pixel);
      // A border pixel beyond the distortion model's reach does not round-trip.
      if (!ray.allFinite() || (camera.ImgFromCam(ray) - pixel).norm() > 0.5) continue;
      fov.x_min = std::min(fov.x_min, ray.x());
      fov.x_max = std::max(fov.x_max, ray.x());
      fov.y_min = std::min(fov.y_min, ray.y());
      fov.y_max = std::max(fov.y_max, ray.y());
    }
  }
  if (fov.x_min > fov.x_max || fov.y_min > fov.y_max) {  // no usable border: no limit
    const double inf = std::numeric_limits<double>::infinity();
    return {-inf, inf, -inf, inf};
  }
  // 5 % margin: splatting reaches a pixel or two beyond the border anyway.
  const double mx = 0.05 * (fov.x_max - fov.x_min), my = 0.05 * (fov.y_max - fov.y_min);
  fov.x_min -= mx, fov.x_max += mx, fov.y_min -= my, fov.y_max += my;
  return fov;
}

// The map's points as MapVisibility indexes them: map.points, then map.dense.
class MapPoints {
 public:
  explicit MapPoints(const MapBundle& map)
      : map_(map), num_sparse_(static_cast<int>(map.points.size())),
        size_(num_sparse_ + static_cast<int>(map.dense.size())) {}
  int size() const { return size_; }
  const Eigen::Vector3f& position(int i) const {
    return i < num_sparse_ ? map_.points[i].point_in_world : map_.dense[i - num_sparse_].point_in_world;
  }
  // Dense points without observing images (sensor depth fusion) stay out of the
  // visibility model: drawn as before, left to the z-buffer tests.
  bool modeled(int i) const { return i < num_sparse_ || !map_.dense[i - num_sparse_].views.empty(); }

 private:
  const MapBundle& map_;
  int num_sparse_, size_;
};

std::vector<uint16_t> CountSeenThrough(const MapBundle& map, const MapPoints& points) {
  const int num_sparse = static_cast<int>(map.points.size());
  const int num_points = points.size();
  std::vector<uint16_t> count(num_points, 0);
  std::vector<int> observed_in(num_points, -1);
  // Per image, the dense points its depth map saw: their pixels carve like keypoints.
  std::vector<std::vector<int>> dense_of_image(map.images.size());
  for (size_t d = 0; d < map.dense.size(); ++d)
    for (uint32_t k : map.dense[d].views)
      if (k < map.images.size()) dense_of_image[k].push_back(num_sparse + static_cast<int>(d));
  std::map<std::string, FieldOfView> fov_of;
  for (size_t k = 0; k < map.images.size(); ++k) {
    const MapImage& image = map.images[k];
    const auto camera_it = map.cameras.find(image.camera_id);
    if (camera_it == map.cameras.end()) continue;
    const Camera& camera = camera_it->second;
    if (!fov_of.count(image.camera_id)) fov_of[image.camera_id] = ComputeFieldOfView(camera);
    const FieldOfView& fov = fov_of[image.camera_id];
    const int cells_x = (camera.width + kCarveCell - 1) / kCarveCell;
    const int cells_y = (camera.height + kCarveCell - 1) / kCarveCell;
    std::vector<float> free_depth(static_cast<size_t>(cells_x) * cells_y, 0.f);  // 0 = unknown
    const Eigen::Matrix3d R = image.cam_from_world.RotationMatrix();
    const Eigen::Vector3d t = image.cam_from_world.translation;
    auto observe = [&](const Eigen::Vector2d& pixel, float z) {
      const int cx = static_cast<int>(std::lround(pixel.x())) / kCarveCell;
      const int cy = static_cast<int>(std::lround(pixel.y())) / kCarveCell;
      if (!(z > 0) || cx < 0 || cy < 0 || cx >= cells_x || cy >= cells_y) return;
      float& cell = free_depth[cy * cells_x + cx];
      cell = cell == 0.f ? z : std::min(cell, z);
    };
    const size_t num_keypoints = std::min(image.keypoints.size(), image.point_ids.size());
    for (size_t j = 0; j < num_keypoints; ++j) {
      const int id = image.point_ids[j];
      if (id < 0 || id >= num_sparse) continue;
      observed_in[id] = static_cast<int>(k);
      const float z = static_cast<float>((R * map.points[id].point_in_world.cast<double>() + t).z());
      const cv::Point2f& kp = image.keypoints[j].pt;
      observe(Eigen::Vector2d(kp.x, kp.y), z);
    }
    for (int id : dense_of_image[k]) {
      observed_in[id] = static_cast<int>(k);
      const Eigen::Vector3d point_in_cam = R * points.position(id).cast<double>() + t;
      if (!(point_in_cam.z() > 0)) continue;
      observe(camera.ImgFromCam(point_in_cam), static_cast<float>(point_in_cam.z()));
    }
    cv::parallel_for_(cv::Range(0, num_points), [&](const cv::Range& range) {
      for (int i = range.start; i < range.end; ++i) {
        if (observed_in[i] == static_cast<int>(k) || !points.modeled(i)) continue;
        const Eigen::Vector3d point_in_cam = R * points.position(i).cast<double>() + t;
        const double z = point_in_cam.z();
        if (!(z > 0)) continue;
        const double x = point_in_cam.x() / z, y = point_in_cam.y() / z;
        if (x < fov.x_min || x > fov.x_max || y < fov.y_min || y > fov.y_max) continue;
        const Eigen::Vector2d pixel = camera.ImgFromCam(point_in_cam);
        const int cx = static_cast<int>(std::lround(pixel.x())) / kCarveCell;
        const int cy = static_cast<int>(std::lround(pixel.y())) / kCarveCell;
        if (pixel.x() < 0 || pixel.y() < 0 || cx >= cells_x || cy >= cells_y) continue;
        const float free = free_depth[cy * cells_x + cx];
        if (free > 0 && z * (1 + kSeenThroughRatio) < free && count[i] < UINT16_MAX) ++count[i];
      }
    });
  }
  return count;
}


}  // namespace

MapVisibility::MapVisibility(const MapBundle& map)
    : begin_(map.points.size() + map.dense.size() + 1, 0),
      normals_(map.points.size() + map.dense.size(), Eigen::Vector3f::Zero()),
      spacing_(map.points.size() + map.dense.size(), 0.f) {
  const MapPoints points(map);
  const int num_sparse = static_cast<int>(map.points.size());
  const int num_points = points.size();
  const int num_images = static_cast<int>(map.images.size());
  centers_.reserve(map.images.size());
  for (const MapImage& image : map.images) centers_.push_back(CameraCenterInWorld(image.cam_from_world));
  // Counting sort of the (point, image) observations by point.
  for (const MapImage& image : map.images)
    for (int32_t id : image.point_ids)
      if (id >= 0 && id < num_sparse) ++begin_[id + 1];
  for (size_t d = 0; d < map.dense.size(); ++d)
    for (uint32_t k : map.dense[d].views)
      if (static_cast<int64_t>(k) < num_images) ++begin_[num_sparse + d + 1];
  for (int i = 0; i < num_points; ++i) begin_[i + 1] += begin_[i];
  image_of_.resize(begin_[num_points]);
  std::vector<int> fill(begin_.begin(), begin_.end() - 1);
  for (size_t k = 0; k < map.images.size(); ++k)
    for (int32_t id : map.images[k].point_ids)
      if (id >= 0 && id < num_sparse) image_of_[fill[id]++] = static_cast<int>(k);
  for (size_t d = 0; d < map.dense.size(); ++d)
    for (uint32_t k : map.dense[d].views)
      if (static_cast<int64_t>(k) < num_images) image_of_[fill[num_sparse + d]++] = static_cast<int>(k);
  const std::vector<uint16_t> seen_through = CountSeenThrough(map, points);
  seen_through_.assign(num_points, 0);
  std::vector<int> solid;  // the points the tangent planes are fitted to
  for (int i = 0; i < num_points; ++i) {
    if (!points.modeled(i)) continue;
    if (seen_through[i] >= kMinSeenThrough)
      seen_through_[i] = 1;
    else
      solid.push_back(i);
  }
  const int num_solid = static_cast<int>(solid.size());
  if (num_solid < kMinNormalNeighbours + 1) return;

  std::vector<float> xyz(3 * static_cast<size_t>(num_solid));
  for (int s = 0; s < num_solid; ++s)
    for (int c = 0; c < 3; ++c) xyz[3 * s + c] = points.position(solid[s])[c];
  const flann::Matrix<float> data(xyz.data(), num_solid, 3);
  flann::Index<flann::L2_Simple<float>> index(data, flann::KDTreeSingleIndexParams(12, false));
  index.buildIndex();
  const int k = std::min(kNormalNeighbours + 1, num_solid);  // + the point itself
  std::vector<int> indices(static_cast<size_t>(num_solid) * k);
  std::vector<float> distances(indices.size());
  flann::Matrix<int> index_matrix(indices.data(), num_solid, k);
  flann::Matrix<float> distance_matrix(distances.data(), num_solid, k);
  index.knnSearch(data, index_matrix, distance_matrix, k, flann::SearchParams(flann::FLANN_CHECKS_UNLIMITED));

  cv::parallel_for_(cv::Range(0, num_solid), [&](const cv::Range& range) {
    std::vector<Eigen::Vector3d> neighbours;
    neighbours.reserve(k);
    for (int s = range.start; s < range.end; ++s) {
      const int i = solid[s];
      if (k > kSpacingNeighbour) spacing_[i] = std::sqrt(distances[s * k + kSpacingNeighbour]);
      if (begin_[i] == begin_[i + 1]) continue;
      neighbours.clear();
      for (int j = 0; j < k; ++j) {
        if (distances[s * k + j] > kNormalRadius * kNormalRadius) continue;
        neighbours.push_back(points.position(solid[indices[s * k + j]]).cast<double>());
      }
      if (static_cast<int>(neighbours.size()) < kMinNormalNeighbours) continue;
      const std::optional<PlaneFit> fit = FitPlane(neighbours);
      if (!fit || !fit->IsFlat(kMaxFlatness)) continue;
      Eigen::Vector3d normal = fit->plane.normal();
      // Face the observers; observers on both sides mean the patch is not one
      // opaque surface (thin structures, merged tracks across an edge): no normal.
      const Eigen::Vector3d point = points.position(i).cast<double>();
      int above = 0, below = 0;
      for (int o = begin_[i]; o < begin_[i + 1]; ++o) {
        const double side = normal.dot(centers_[image_of_[o]] - point);
        (side >= 0 ? above : below)++;
      }
      if (above > 0 && below > 0) continue;
      if (below > 0) normal = -normal;
      normals_[i] = normal.cast<float>();
    }
  });
}

bool MapVisibility::Visible(int point, const Eigen::Vector3d& point_in_world, const Eigen::Vector3d& query_center,
                            const ReprojectOptions& options) const {
  if (point < 0 || point >= num_points() || begin_[point] == begin_[point + 1]) return true;
  const Eigen::Vector3d to_query = query_center - point_in_world;
  const double query_distance = to_query.norm();
  if (!(query_distance > 0)) return false;
  const Eigen::Vector3f& normal = normals_[point];
  const bool flat = normal.squaredNorm() > 0.5f;
  if (flat && normal.cast<double>().dot(to_query) <
                  std::sin(options.min_elevation_deg * M_PI / 180.0) * query_distance)
    return false;
  // On a flat patch every observer is on the query's side; elsewhere an observer
  // must look from near the query's direction.
  const double cos_max = flat ? -1.0 : std::cos(options.max_view_angle_deg * M_PI / 180.0);
  for (int k = begin_[point]; k < begin_[point + 1]; ++k) {
    const Eigen::Vector3d to_observer = centers_[image_of_[k]] - point_in_world;
    const double observer_distance = to_observer.norm();
    if (query_distance > options.max_distance_ratio * observer_distance) continue;
    if (to_query.dot(to_observer) >= cos_max * query_distance * observer_distance) return true;
  }
  return false;
}

namespace {

// A point's candidate pixel after projection.
struct Projected {
  int u, v;
  float depth;
  int index;  // into the concatenation [points, dense]
};

// A sparse point on a flat patch as an occluder: a disc in its tangent plane
// (camera frame).
struct Disc {
  Eigen::Vector3d center, normal;
  double radius;
};

// Whether the segment from the camera centre to `point` (camera frame) crosses
// `disc` at a depth below depth(point) / (1 + ratio).
bool DiscHides(const Disc& disc, const Eigen::Vector3d& point, double ratio) {
  const double along = disc.normal.dot(point);
  if (std::abs(along) < 1e-12) return false;
  const double s = disc.normal.dot(disc.center) / along;  // crossing = s * point
  if (!(s > 0 && s * (1 + ratio) < 1)) return false;
  return (s * point - disc.center).squaredNorm() <= disc.radius * disc.radius;
}

// 64-bit hash of everything MapVisibility reads from a map.
class ContentHash {
 public:
  void Add(uint64_t word) {
    hash_ ^= word * 0x9E3779B97F4A7C15ull;
    hash_ = ((hash_ << 31) | (hash_ >> 33)) * 0xC2B2AE3D27D4EB4Full;
  }
  void Add(double value) {
    uint64_t word;
    std::memcpy(&word, &value, sizeof word);
    Add(word);
  }
  void Add(const std::string& text) {
    Add(static_cast<uint64_t>(text.size()));
    for (unsigned char c : text) Add(static_cast<uint64_t>(c));
  }
  uint64_t value() const { return hash_; }

 private:
  uint64_t hash_ = 0x84222325CBF29CE4ull;
};

// The map's dense block index when it fits map.dense: the same point count, and a
// sample of its copied positions equal to the cloud's (a cloud changed after its
// index was built is caught here without hashing it every query).
bool IndexFits(const DenseBlockIndex& index, const std::vector<DensePoint>& dense) {
  if (index.num_points() != static_cast<int>(dense.size())) return false;
  constexpr int kSamples = 64;
  const int64_t n = index.num_points();
  for (int s = 0; s < kSamples && n > 0; ++s) {
    const uint32_t k = static_cast<uint32_t>((n - 1) * s / std::max(1, kSamples - 1));
    if (index.position(k) != dense[index.dense_index(k)].point_in_world) return false;
  }
  return true;
}

// The camera model, size and parameters.
uint64_t CameraKey(const Camera& camera) {
  ContentHash hash;
  hash.Add(static_cast<uint64_t>(camera.model));
  hash.Add(static_cast<uint64_t>(camera.width) << 32 | static_cast<uint32_t>(camera.height));
  for (double param : camera.params) hash.Add(param);
  return hash.value();
}

uint64_t VisibilityKey(const MapBundle& map, const DenseBlockIndex& blocks) {
  ContentHash hash;
  hash.Add(static_cast<uint64_t>(map.points.size()));
  for (const MapPoint& point : map.points) {
    uint64_t xy, z;
    std::memcpy(&xy, point.point_in_world.data(), sizeof xy);
    uint32_t z32;
    std::memcpy(&z32, point.point_in_world.data() + 2, sizeof z32);
    z = z32;
    hash.Add(xy);
    hash.Add(z);
  }
  // The dense cloud's positions and observers, hashed when its index was built.
  hash.Add(static_cast<uint64_t>(map.dense.size()));
  hash.Add(blocks.content_key());
  for (const auto& [id, camera] : map.cameras) {
    hash.Add(id);
    hash.Add(CameraKey(camera));
  }
  hash.Add(static_cast<uint64_t>(map.images.size()));
  for (const MapImage& image : map.images) {
    hash.Add(image.camera_id);
    for (int c = 0; c < 4; ++c) hash.Add(image.cam_from_world.rotation.coeffs()[c]);
    for (int c = 0; c < 3; ++c) hash.Add(image.cam_from_world.translation[c]);
    hash.Add(static_cast<uint64_t>(image.keypoints.size()));
    for (const cv::KeyPoint& keypoint : image.keypoints) {
      uint64_t xy;
      std::memcpy(&xy, &keypoint.pt, sizeof xy);
      hash.Add(xy);
    }
    hash.Add(static_cast<uint64_t>(image.point_ids.size()));
    for (int32_t id : image.point_ids) hash.Add(static_cast<uint64_t>(static_cast<uint32_t>(id)));
  }
  return hash.value();
}

// A small most-recent-first cache of data derived from a map, by content key.
template <typename T>
class ContentCache {
 public:
  template <typename Make>
  std::shared_ptr<const T> Get(uint64_t key, Make make) {
    constexpr size_t kKept = 4;
    std::lock_guard<std::mutex> lock(mutex_);
    for (size_t i = 0; i < kept_.size(); ++i) {
      if (kept_[i].first != key) continue;
      std::rotate(kept_.begin(), kept_.begin() + i, kept_.begin() + i + 1);
      return kept_.front().second;
    }
    auto value = std::make_shared<const T>(make());
    kept_.insert(kept_.begin(), {key, value});
    if (kept_.size() > kKept) kept_.pop_back();
    return value;
  }

 private:
  std::mutex mutex_;
  std::vector<std::pair<uint64_t, std::shared_ptr<const T>>> kept_;
};

// The block index ReprojectMap projects map.dense by: the map's own, else one built
// and kept by the cloud's content (maps assembled in code).
std::shared_ptr<const DenseBlockIndex> BlocksOf(const MapBundle& map) {
  if (map.dense_blocks && IndexFits(*map.dense_blocks, map.dense)) return map.dense_blocks;
  static ContentCache<DenseBlockIndex> cache;
  return cache.Get(DenseBlockIndex::ContentKey(map.dense), [&] { return DenseBlockIndex::Build(map.dense); });
}

std::shared_ptr<const MapVisibility> SharedVisibility(const MapBundle& map, const DenseBlockIndex& blocks) {
  static ContentCache<MapVisibility> cache;
  return cache.Get(VisibilityKey(map, blocks), [&] { return MapVisibility(map); });
}

// Where in the field of view the camera's distortion does not fold, so that points
// there need no per-point fold test (an iterative unprojection, most of the cost
// of projecting a point through a distorted camera). The field of view is cut into
// kCellsX x kCellsY cells of the normalised image plane; a cell is fold-free when
// each of its (kSamples + 1)^2 sample points, corners and edges included,
// unprojects to its own ray. The distortion polynomials are smooth, so a fold
// cannot pass between samples a few thousandths of the field of view apart and
// leave them all intact, except within about that distance of a fold line, where a
// neighbouring cell's samples fail.
class FoldFreeCells {
 public:
  FoldFreeCells(const Camera& camera, const FieldOfView& fov) : fov_(fov) {
    if (!std::isfinite(fov.x_min) || !camera.HasDistortion()) return;
    const double step_x = (fov.x_max - fov.x_min) / (kCellsX * kSamples);
    const double step_y = (fov.y_max - fov.y_min) / (kCellsY * kSamples);
    const int nx = kCellsX * kSamples + 1, ny = kCellsY * kSamples + 1;
    std::vector<uint8_t> sample_ok(static_cast<size_t>(nx) * ny);
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) {
        const Eigen::Vector3d point(fov.x_min + i * step_x, fov.y_min + j * step_y, 1.0);
        const Eigen::Vector3d ray = camera.CamFromImg(camera.ImgFromCam(point));
        sample_ok[j * nx + i] =
            ray.allFinite() && std::abs(ray.x() - point.x()) + std::abs(ray.y() - point.y()) <= 1e-6;
      }
    free_.assign(kCellsX * kCellsY, 1);
    for (int cy = 0; cy < kCellsY; ++cy)
      for (int cx = 0; cx < kCellsX; ++cx)
        for (int j = 0; j <= kSamples; ++j)
          for (int i = 0; i <= kSamples; ++i)
            if (!sample_ok[(cy * kSamples + j) * nx + cx * kSamples + i]) free_[cy * kCellsX + cx] = 0;
    scale_x_ = kCellsX / (fov.x_max - fov.x_min);
    scale_y_ = kCellsY / (fov.y_max - fov.y_min);
  }
  // Whether normalised coordinates (x, y), inside the field of view, are in a
  // fold-free cell. False for every point of an undistorted camera (it needs no test).
  bool Contains(double x, double y) const {
    if (free_.empty()) return false;
    const int cx = std::clamp(static_cast<int>((x - fov_.x_min) * scale_x_), 0, kCellsX - 1);
    const int cy = std::clamp(static_cast<int>((y - fov_.y_min) * scale_y_), 0, kCellsY - 1);
    return free_[cy * kCellsX + cx] != 0;
  }

 private:
  static constexpr int kCellsX = 32, kCellsY = 24, kSamples = 4;
  FieldOfView fov_;
  std::vector<uint8_t> free_;  // per cell; empty: none known
  double scale_x_ = 0, scale_y_ = 0;
};

// What one ReprojectMap call projects with.
struct QueryView {
  const Camera* camera = nullptr;
  const ReprojectOptions* options = nullptr;
  Eigen::Matrix3d R;
  Eigen::Vector3d t;
  FieldOfView fov;
  bool distorted = false;
  const FoldFreeCells* fold_free = nullptr;  // with `distorted`
  const internal::PixelProjection* pixel = nullptr;  // camera->ImgFromCam, inlined
  double focal = 0;
  Eigen::Vector3d center;  // the query camera's centre, world frame
};

// Projects a point: false when it is outside the depth range or the field of view,
// folded by the distortion, or off the image by more than the splat radius.
bool Project(const QueryView& view, const Eigen::Vector3d& point_in_world, Projected* out) {
  const ReprojectOptions& options = *view.options;
  const Eigen::Vector3d point_in_cam = view.R * point_in_world + view.t;
  const double z = point_in_cam.z();
  if (!(z >= options.min_depth && z <= options.max_depth)) return false;
  const double x = point_in_cam.x() / z, y = point_in_cam.y() / z;
  if (x < view.fov.x_min || x > view.fov.x_max || y < view.fov.y_min || y > view.fov.y_max) return false;
  const Eigen::Vector2d pixel = (*view.pixel)(point_in_cam);
  if (view.distorted && !view.fold_free->Contains(x, y)) {
    // Inside the field of view the distortion may still fold (its polynomial turns
    // back); a folded point does not unproject to its own ray.
    const Eigen::Vector3d ray = view.camera->CamFromImg(pixel);
    if (!ray.allFinite() || std::abs(ray.x() - x) + std::abs(ray.y() - y) > 1e-3) return false;
  }
  constexpr double kFar = 1e9;  // pixels; also rejects NaN
  if (!(std::abs(pixel.x()) < kFar && std::abs(pixel.y()) < kFar)) return false;
  const int u = internal::RoundToPixel(pixel.x());
  const int v = internal::RoundToPixel(pixel.y());
  const int r = options.splat_radius;
  if (u < -r || v < -r || u >= view.camera->width + r || v >= view.camera->height + r) return false;
  out->u = u;
  out->v = v;
  out->depth = static_cast<float>(z);
  return true;
}

// Whether any point inside the block's bounds can pass Project's depth and
// field-of-view tests; those are linear inequalities in the camera frame (x <=
// x_max z, ...), so a box whose 8 corners all fail one of them holds no such point.
// `screen_area`: the area of the pixel rectangle the box projects into (pinhole
// approximation, px^2), or infinity when part of it is nearer than min_depth.
bool BlockInView(const QueryView& view, const DenseBlock& block, double* screen_area) {
  const ReprojectOptions& options = *view.options;
  double z_min = std::numeric_limits<double>::infinity(), z_max = -z_min;
  double x_min = z_min, x_max = -z_min, y_min = z_min, y_max = -z_min;  // x/z, y/z
  // Per plane, whether every corner so far lies outside it.
  bool left = true, right = true, top = true, bottom = true;
  for (int c = 0; c < 8; ++c) {
    const Eigen::Vector3d corner((c & 1 ? block.max_corner : block.min_corner).x(),
                                 (c & 2 ? block.max_corner : block.min_corner).y(),
                                 (c & 4 ? block.max_corner : block.min_corner).z());
    const Eigen::Vector3d p = view.R * corner + view.t;
    z_min = std::min(z_min, p.z());
    z_max = std::max(z_max, p.z());
    left = left && p.x() < view.fov.x_min * p.z();
    right = right && p.x() > view.fov.x_max * p.z();
    top = top && p.y() < view.fov.y_min * p.z();
    bottom = bottom && p.y() > view.fov.y_max * p.z();
    x_min = std::min(x_min, p.x() / p.z()), x_max = std::max(x_max, p.x() / p.z());
    y_min = std::min(y_min, p.y() / p.z()), y_max = std::max(y_max, p.y() / p.z());
  }
  if (z_max < options.min_depth || z_min > options.max_depth) return false;
  if (left || right || top || bottom) return false;
  *screen_area = z_min < options.min_depth
                     ? std::numeric_limits<double>::infinity()
                     : (view.focal * (x_max - x_min) + 1) * (view.camera->FocalY() * (y_max - y_min) + 1);
  return true;
}

// The end of the block's points to draw: its coarsest level with at least
// lod_points_per_px points per pixel of `screen_area`, else all of them.
uint32_t LevelOfDetailEnd(const DenseBlockIndex& index, const DenseBlock& block, const QueryView& view,
                          double screen_area) {
  const double density = view.options->lod_points_per_px;
  if (!(density > 0) || !std::isfinite(screen_area)) return block.end;
  for (int l = 0; l < index.options().levels; ++l)
    if (block.level_end[l] - block.begin >= density * screen_area) return block.level_end[l];
  return block.end;
}

// Projection is independent per point. keep: 0 = out of view, 1 = drawn, 2 =
// hidden (fails a visibility test: not drawn, still occludes what is behind it).
enum : uint8_t { kOut = 0, kDrawn = 1, kHidden = 2 };

struct Candidates {
  std::vector<Projected> projected;  // Projected::index: MapVisibility's index
  std::vector<uint8_t> keep;
};

// The map's sparse points, then the dense points of the blocks in view, projected
// and put to the visibility test. Each block writes its own slots, so the result
// does not depend on how the work is split between threads.
Candidates ProjectCandidates(const MapBundle& map, const DenseBlockIndex* blocks, const QueryView& view,
                             const MapVisibility* visibility, ReprojectStats* stats) {
  const ReprojectOptions& options = *view.options;
  const int num_sparse = static_cast<int>(map.points.size());
  std::vector<uint32_t> range_begin, range_end;  // in block order, the dense points to draw
  if (blocks != nullptr) {
    stats->blocks = static_cast<int>(blocks->blocks().size());
    stats->dense_points = blocks->num_points();
    for (const DenseBlock& block : blocks->blocks()) {
      double screen_area = std::numeric_limits<double>::infinity();
      if (options.cull_blocks && !BlockInView(view, block, &screen_area)) continue;
      range_begin.push_back(block.begin);
      range_end.push_back(LevelOfDetailEnd(*blocks, block, view, screen_area));
    }
  }
  const int num_ranges = static_cast<int>(range_begin.size());
  std::vector<int64_t> slot(num_ranges + 1, num_sparse);  // first candidate of each range
  for (int b = 0; b < num_ranges; ++b) slot[b + 1] = slot[b] + (range_end[b] - range_begin[b]);
  stats->blocks_in_view = num_ranges;
  stats->dense_drawn = slot[num_ranges] - num_sparse;

  Candidates out;
  out.projected.resize(slot[num_ranges]);
  out.keep.assign(out.projected.size(), kOut);
  auto test = [&](int64_t c, int index, const Eigen::Vector3f& position) {
    const Eigen::Vector3d point_in_world = position.cast<double>();
    Projected& p = out.projected[c];
    if (!Project(view, point_in_world, &p)) return;
    if (visibility != nullptr && visibility->seen_through(index)) return;
    p.index = index;
    const bool visible = visibility == nullptr || visibility->Visible(index, point_in_world, view.center, options);
    out.keep[c] = visible ? kDrawn : kHidden;
  };
  cv::parallel_for_(cv::Range(0, num_sparse), [&](const cv::Range& range) {
    for (int i = range.start; i < range.end; ++i) test(i, i, map.points[i].point_in_world);
  });
  cv::parallel_for_(cv::Range(0, num_ranges), [&](const cv::Range& range) {
    for (int b = range.start; b < range.end; ++b)
      for (uint32_t k = range_begin[b]; k < range_end[b]; ++k)
        test(slot[b] + (k - range_begin[b]), num_sparse + static_cast<int>(blocks->dense_index(k)),
             blocks->position(k));
  });
  stats->points_in_view = out.projected.size() - std::count(out.keep.begin(), out.keep.end(), kOut);
  return out;
}

// Disc occlusion (see ReprojectOptions::disc_spacing_factor): discs are binned into
// image tiles by their projected extent; each drawn point is tested against the
// discs of its tile, exactly, in 3D. Marks the points a disc hides kHidden.
void HideBehindDiscs(const MapBundle& map, const QueryView& view, const MapVisibility& visibility,
                     size_t modeled_end, Candidates* candidates) {
  const ReprojectOptions& options = *view.options;
  const int width = view.camera->width, height = view.camera->height;
  const MapPoints points(map);
  const std::vector<Projected>& projected = candidates->projected;
  std::vector<uint8_t>& keep = candidates->keep;
  // Candidates past modeled_end are points MapVisibility does not model (no disc,
  // not tested against discs).
  const int num_candidates = static_cast<int>(std::min(modeled_end, projected.size()));
  constexpr int kTile = 16;
  const int tiles_x = (width + kTile - 1) / kTile, tiles_y = (height + kTile - 1) / kTile;
  std::vector<Disc> discs;
  std::vector<std::vector<int>> tile_discs(static_cast<size_t>(tiles_x) * tiles_y);
  for (int c = 0; c < num_candidates; ++c) {
    if (keep[c] == kOut) continue;
    const Projected& p = projected[c];
    if (visibility.normal(p.index).squaredNorm() <= 0.5f) continue;  // not on a flat patch
    Disc disc;
    disc.center = view.R * points.position(p.index).cast<double>() + view.t;
    disc.normal = view.R * visibility.normal(p.index).cast<double>();
    disc.radius = std::max(options.occlusion_footprint, options.disc_spacing_factor * visibility.spacing(p.index));
    // The disc's near edge may be up to `radius` closer than its centre.
    const double near = std::max(options.min_depth, disc.center.z() - disc.radius);
    const int reach =
        static_cast<int>(std::min<double>(options.max_disc_px, std::ceil(view.focal * disc.radius / near)));
    const int tx0 = std::max(0, (p.u - reach) / kTile), tx1 = std::min(tiles_x - 1, (p.u + reach) / kTile);
    const int ty0 = std::max(0, (p.v - reach) / kTile), ty1 = std::min(tiles_y - 1, (p.v + reach) / kTile);
    if (p.u + reach < 0 || p.v + reach < 0) continue;
    const int id = static_cast<int>(discs.size());
    discs.push_back(disc);
    for (int ty = ty0; ty <= ty1; ++ty)
      for (int tx = tx0; tx <= tx1; ++tx) tile_discs[ty * tiles_x + tx].push_back(id);
  }
  // Nearest first, so that a point stops at the first disc that cannot reach in
  // front of it.
  std::vector<double> near_depth(discs.size());
  for (size_t d = 0; d < discs.size(); ++d) near_depth[d] = discs[d].center.z() - discs[d].radius;
  cv::parallel_for_(cv::Range(0, static_cast<int>(tile_discs.size())), [&](const cv::Range& range) {
    for (int tile = range.start; tile < range.end; ++tile)
      std::sort(tile_discs[tile].begin(), tile_discs[tile].end(),
                [&](int a, int b) { return near_depth[a] < near_depth[b]; });
  });
  std::vector<uint8_t> hidden(num_candidates, 0);
  cv::parallel_for_(cv::Range(0, num_candidates), [&](const cv::Range& range) {
    for (int c = range.start; c < range.end; ++c) {
      // Dense points without observing images keep to the z-buffer tests, as
      // before they could have observers: tested against the sparse points'
      // discs too, a --dense map's prior lost coverage (tiny seed 7: 0.62 -> 0.58).
      const Projected& p = projected[c];
      if (keep[c] != kDrawn || !points.modeled(p.index)) continue;
      const int tx = std::clamp(p.u, 0, width - 1) / kTile, ty = std::clamp(p.v, 0, height - 1) / kTile;
      const Eigen::Vector3d point = view.R * points.position(p.index).cast<double>() + view.t;
      const double reach_depth = point.z() / (1 + options.see_through_ratio);
      for (int id : tile_discs[ty * tiles_x + tx]) {
        if (near_depth[id] >= reach_depth) break;
        if (DiscHides(discs[id], point, options.see_through_ratio)) {
          hidden[c] = 1;
          break;
        }
      }
    }
  });
  for (int c = 0; c < num_candidates; ++c)
    if (hidden[c]) keep[c] = kHidden;
}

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

// The z-buffer of the drawn points (nearest wins; `winner` holds the candidate); over
// every point in view (hidden ones too, as occluders) the nearest depth in each
// pixel's see-through window; and the footprint occlusion (see ReprojectOptions)
// of the points that are not discs: points are binned by footprint size into
// power-of-two levels, and per level a min filter of that size spreads each point's
// depth over its footprint, so the cost does not grow with the number of points.
// (A square footprint on a surface seen at a grazing angle hides that surface's own
// farther points: flat patches are discs instead.) `is_disc(candidate)`.
// A splat is the minimum over a square, so each candidate writes its own pixel only
// (in an image padded by the splat radius) and the squares are min filters over
// those pixels: the same values as drawing every splat, at a fraction of the writes.
template <typename IsDisc>
void SplatAndOcclude(const QueryView& view, const Candidates& candidates, IsDisc is_disc, cv::Mat* zbuffer,
                     cv::Mat* winner, cv::Mat* local_min) {
  const ReprojectOptions& options = *view.options;
  const int width = view.camera->width, height = view.camera->height;
  const int r = options.splat_radius;
  const float kNone = std::numeric_limits<float>::max();
  std::vector<Nearest> drawn((height + 2 * r) * static_cast<size_t>(width + 2 * r), kNoPoint);
  cv::Mat all_min(height + 2 * r, width + 2 * r, CV_32F, cv::Scalar(kNone));  // drawn and hidden
  std::vector<cv::Mat> levels;
  std::vector<int> level_radius;
  if (options.occlusion_footprint > 0)
    for (int radius = 1; radius <= options.max_footprint_px; radius *= 2) {
      levels.emplace_back(height, width, CV_32F, cv::Scalar(kNone));
      level_radius.push_back(radius);
    }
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
        if (levels.empty() || p.u < 0 || p.v < 0 || p.u >= width || p.v >= height || is_disc(static_cast<int>(c)))
          continue;
        const double footprint = view.focal * options.occlusion_footprint / p.depth;
        int level = 0;
        while (level + 1 < static_cast<int>(levels.size()) && level_radius[level + 1] <= footprint) ++level;
        float& z = levels[level].at<float>(p.v, p.u);
        z = std::min(z, p.depth);
      }
    }
  });
  // The splat squares: rows, then columns (the minimum is separable).
  std::vector<Nearest> rows((height + 2 * r) * static_cast<size_t>(width), kNoPoint);
  cv::parallel_for_(cv::Range(0, height + 2 * r), [&](const cv::Range& range) {
    for (int y = range.start; y < range.end; ++y)
      for (int u = 0; u < width; ++u) {
        Nearest best = kNoPoint;
        for (int k = 0; k <= 2 * r; ++k) best = std::min(best, drawn[y * static_cast<size_t>(padded_width) + u + k]);
        rows[y * static_cast<size_t>(width) + u] = best;
      }
  });
  *zbuffer = cv::Mat(height, width, CV_32F, cv::Scalar(0));
  *winner = cv::Mat(height, width, CV_32S, cv::Scalar(-1));
  cv::parallel_for_(cv::Range(0, height), [&](const cv::Range& range) {
    for (int v = range.start; v < range.end; ++v) {
      float* z_row = zbuffer->ptr<float>(v);
      int* id_row = winner->ptr<int>(v);
      for (int u = 0; u < width; ++u) {
        Nearest best = kNoPoint;
        for (int k = 0; k <= 2 * r; ++k) best = std::min(best, rows[(v + k) * static_cast<size_t>(width) + u]);
        if (best == kNoPoint) continue;
        z_row[u] = NearestDepth(best);
        id_row[u] = static_cast<int>(static_cast<uint32_t>(best));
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
  if (!levels.empty()) {
    cv::Mat cascade = levels.back(), spread;
    for (int l = static_cast<int>(levels.size()) - 2; l >= 0; --l) {
      erode(cascade, level_radius[l + 1] - level_radius[l], &spread);
      cv::min(levels[l], spread, cascade);
    }
    erode(cascade, level_radius[0], &spread);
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

}  // namespace

SparsePrior ReprojectMap(const MapBundle& map, const Camera& camera,
                         const Rigid3d& cam_from_world, const ReprojectOptions& options,
                         const MapVisibility* visibility) {
  std::string why;
  if (!options.Check(&why)) throw InputError("ReprojectOptions: " + why);
  camera.Validate("ReprojectMap camera");
  Timer timer;
  const int num_sparse = static_cast<int>(map.points.size());
  // Built for every map with a dense cloud, used also when use_dense is off: the
  // visibility cache keys on it.
  const std::shared_ptr<const DenseBlockIndex> blocks =
      map.dense.empty() ? std::make_shared<const DenseBlockIndex>() : BlocksOf(map);
  const bool test_visibility =
      options.test_visibility && (num_sparse > 0 || blocks->any_views()) && !map.images.empty();
  std::shared_ptr<const MapVisibility> shared_visibility;
  if (test_visibility && visibility == nullptr) {
    shared_visibility = SharedVisibility(map, *blocks);
    visibility = shared_visibility.get();
  }
  if (test_visibility && visibility->num_points() != num_sparse + static_cast<int>(map.dense.size()))
    throw InputError("ReprojectMap: the MapVisibility was built for another map");
  if (!test_visibility) visibility = nullptr;
  const bool use_discs = visibility != nullptr && options.disc_spacing_factor > 0;

  QueryView view;
  view.camera = &camera;
  view.options = &options;
  view.R = cam_from_world.RotationMatrix();
  view.t = cam_from_world.translation;
  view.fov = ComputeFieldOfView(camera);
  view.distorted = camera.HasDistortion();
  std::shared_ptr<const FoldFreeCells> fold_free;
  if (view.distorted) {
    static ContentCache<FoldFreeCells> cache;  // by camera: ~13k unprojections each
    fold_free = cache.Get(CameraKey(camera), [&] { return FoldFreeCells(camera, view.fov); });
    view.fold_free = fold_free.get();
  }
  view.focal = camera.FocalX();
  view.center = CameraCenterInWorld(cam_from_world);
  const internal::PixelProjection pixel(camera);
  view.pixel = &pixel;
  SparsePrior prior;
  ReprojectStats& stats = prior.stats;
  Candidates candidates =
      ProjectCandidates(map, options.use_dense && !map.dense.empty() ? blocks.get() : nullptr, view, visibility,
                        &stats);
  stats.project_ms = timer.ElapsedMs();
  timer.Restart();
  // Only points MapVisibility models can be discs or be hidden by them: dense points
  // without observers (sensor depth fusion) are never looked up.
  const int64_t modeled_end = blocks->any_views() ? static_cast<int64_t>(candidates.projected.size()) : num_sparse;
  if (use_discs) HideBehindDiscs(map, view, *visibility, static_cast<size_t>(modeled_end), &candidates);
  stats.discs_ms = timer.ElapsedMs();
  timer.Restart();
  cv::Mat zbuffer, winner, local_min;
  auto is_disc = [&](int c) {
    return use_discs && c < modeled_end && visibility->normal(candidates.projected[c].index).squaredNorm() > 0.5f;
  };
  SplatAndOcclude(view, candidates, is_disc, &zbuffer, &winner, &local_min);
  stats.zbuffer_ms = timer.ElapsedMs();
  timer.Restart();
  WritePrior(map, candidates, zbuffer, winner, local_min, options.see_through_ratio, &prior);
  stats.output_ms = timer.ElapsedMs();
  return prior;
}

}  // namespace dnd
