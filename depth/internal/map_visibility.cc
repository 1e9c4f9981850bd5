#include "depth/internal/map_visibility.h"

#include <algorithm>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <flann/flann.hpp>
#include <opencv2/core.hpp>

#include "core/plane3d.h"
#include "depth/internal/field_of_view.h"

namespace dnd::internal {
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
  FitTangentPlanes(points, solid);
}

// Tangent planes and spacing of the solid points (not seen through), from their
// k nearest solid neighbours.
void MapVisibility::FitTangentPlanes(const MapPoints& points, const std::vector<int>& solid) {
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

}  // namespace dnd::internal
