#include "fusion/point_cloud_filter.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <array>
#include <map>

#include <fmt/format.h>
#include <pcl/features/normal_3d.h>
#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>

#include "core/error.h"

namespace dnd {

bool PointCloudFilterOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = "point-cloud filter: " + m;
    return false;
  };
  if (sor_mean_k > 0 && !(sor_stddev_mul > 0)) return fail("sor_stddev_mul must be > 0");
  if (!std::isfinite(voxel_size) || voxel_size < 0) return fail("voxel_size must be >= 0 metres");
  if (normal_k > 0 && normal_k < 3) return fail("normal_k must be 0 (off) or >= 3");
  return true;
}

std::string PointCloudFilterReport::Summary() const {
  return fmt::format("{} points -> {} after outlier removal -> {} after voxel grid ({} normals estimated)",
                     input_points, after_outlier_removal, after_voxel_grid, normals_estimated);
}

namespace {

pcl::PointCloud<pcl::PointXYZ>::Ptr ToXyz(const std::vector<FusedPoint>& points) {
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  cloud->resize(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    const auto& p = points[i].point_in_world;
    (*cloud)[i] = pcl::PointXYZ(p.x(), p.y(), p.z());
  }
  return cloud;
}

}  // namespace

std::vector<FusedPoint> RemoveStatisticalOutliers(const std::vector<FusedPoint>& points, int mean_k,
                                                  double stddev_mul) {
  if (mean_k <= 0 || static_cast<int>(points.size()) <= mean_k) return points;
  pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor;
  sor.setInputCloud(ToXyz(points));
  sor.setMeanK(mean_k);
  sor.setStddevMulThresh(stddev_mul);
  pcl::Indices kept;
  sor.filter(kept);
  std::sort(kept.begin(), kept.end());
  std::vector<FusedPoint> out;
  out.reserve(kept.size());
  for (auto i : kept) out.push_back(points[i]);
  return out;
}

namespace {

// One PCL voxel-grid pass over a subset whose voxel count fits PCL's 32-bit index.
// Positions, colours, normals and confidences are averaged by PCL
// (downsample_all_data; confidence rides in `curvature`), num_views is summed here
// by the same voxel coordinates PCL uses (floor(x / leaf)).
void VoxelPass(const std::vector<FusedPoint>& points, const std::vector<size_t>& subset, float leaf,
               std::vector<FusedPoint>* out) {
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZRGBNormal>>();
  cloud->resize(subset.size());
  for (size_t k = 0; k < subset.size(); ++k) {
    const FusedPoint& p = points[subset[k]];
    pcl::PointXYZRGBNormal& q = (*cloud)[k];
    q.x = p.point_in_world.x();
    q.y = p.point_in_world.y();
    q.z = p.point_in_world.z();
    q.r = p.color[0];
    q.g = p.color[1];
    q.b = p.color[2];
    q.normal_x = p.normal.x();
    q.normal_y = p.normal.y();
    q.normal_z = p.normal.z();
    q.curvature = p.confidence;
  }
  pcl::VoxelGrid<pcl::PointXYZRGBNormal> grid;
  grid.setInputCloud(cloud);
  grid.setLeafSize(leaf, leaf, leaf);
  grid.setDownsampleAllData(true);
  pcl::PointCloud<pcl::PointXYZRGBNormal> filtered;
  grid.filter(filtered);

  auto cell_of = [leaf](float x, float y, float z) {
    return std::array<int64_t, 3>{static_cast<int64_t>(std::floor(x / leaf)), static_cast<int64_t>(std::floor(y / leaf)),
                                  static_cast<int64_t>(std::floor(z / leaf))};
  };
  std::map<std::array<int64_t, 3>, int> views_by_cell;
  for (size_t k = 0; k < subset.size(); ++k) {
    const auto& p = points[subset[k]].point_in_world;
    views_by_cell[cell_of(p.x(), p.y(), p.z())] += points[subset[k]].num_views;
  }
  // Centroids lie inside their voxel, so the centroid's cell is the voxel's cell.
  for (const auto& q : filtered) {
    FusedPoint p;
    p.point_in_world = Eigen::Vector3f(q.x, q.y, q.z);
    p.color = Eigen::Matrix<uint8_t, 3, 1>(q.r, q.g, q.b);
    const Eigen::Vector3f n(q.normal_x, q.normal_y, q.normal_z);
    if (n.norm() > 1e-6f) p.normal = n.normalized();
    p.confidence = q.curvature;
    auto it = views_by_cell.find(cell_of(q.x, q.y, q.z));
    // A centroid rounded across a voxel face misses its cell; it came from >= 1 view.
    p.num_views = it != views_by_cell.end() ? it->second : 1;
    out->push_back(p);
  }
}

}  // namespace

std::vector<FusedPoint> VoxelGridDownsample(const std::vector<FusedPoint>& points, double voxel_size) {
  if (voxel_size <= 0 || points.empty()) return points;
  const float leaf = static_cast<float>(voxel_size);
  // PCL indexes voxels with 32-bit integers and refuses larger grids (a venue at
  // 1 cm exceeds that), so split into slabs along x at voxel-aligned boundaries;
  // PCL's voxels are aligned to multiples of the leaf size, so slabs agree.
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max());
  Eigen::Vector3f hi = -lo;
  for (const auto& p : points) {
    lo = lo.cwiseMin(p.point_in_world);
    hi = hi.cwiseMax(p.point_in_world);
  }
  const double ny = std::floor(hi.y() / leaf) - std::floor(lo.y() / leaf) + 1;
  const double nz = std::floor(hi.z() / leaf) - std::floor(lo.z() / leaf) + 1;
  const double max_cells = 0.25 * static_cast<double>(std::numeric_limits<int32_t>::max());
  const int64_t slab_cells = std::max<int64_t>(1, static_cast<int64_t>(max_cells / (ny * nz)));
  std::map<int64_t, std::vector<size_t>> slabs;
  for (size_t i = 0; i < points.size(); ++i) {
    const int64_t ix = static_cast<int64_t>(std::floor(points[i].point_in_world.x() / leaf));
    slabs[ix >= 0 ? ix / slab_cells : -((-ix - 1) / slab_cells) - 1].push_back(i);
  }
  std::vector<FusedPoint> out;
  for (const auto& [slab, subset] : slabs) VoxelPass(points, subset, leaf, &out);
  return out;
}

std::size_t EstimateNormals(std::vector<FusedPoint>* points, int k, bool recompute, const Eigen::Vector3f& viewpoint) {
  if (k <= 0 || points->size() < 3) return 0;
  auto cloud = ToXyz(*points);
  pcl::NormalEstimation<pcl::PointXYZ, pcl::Normal> estimator;
  estimator.setInputCloud(cloud);
  estimator.setSearchMethod(pcl::make_shared<pcl::search::KdTree<pcl::PointXYZ>>());
  estimator.setKSearch(std::min<int>(k, static_cast<int>(points->size())));
  estimator.setViewPoint(viewpoint.x(), viewpoint.y(), viewpoint.z());
  pcl::PointCloud<pcl::Normal> normals;
  estimator.compute(normals);
  std::size_t estimated = 0;
  for (size_t i = 0; i < points->size(); ++i) {
    FusedPoint& p = (*points)[i];
    const bool has = p.normal.squaredNorm() > 1e-12f;
    if (has && !recompute) continue;
    Eigen::Vector3f n(normals[i].normal_x, normals[i].normal_y, normals[i].normal_z);
    if (!n.allFinite() || n.norm() < 1e-6f) continue;
    n.normalize();
    // PCL already flipped towards the viewpoint; an existing (camera-facing)
    // normal is the better orientation cue where there is one.
    if (has && n.dot(p.normal) < 0) n = -n;
    p.normal = n;
    ++estimated;
  }
  return estimated;
}

std::vector<FusedPoint> FilterPointCloud(const std::vector<FusedPoint>& points, const PointCloudFilterOptions& options,
                                         PointCloudFilterReport* report) {
  std::string why;
  if (!options.Check(&why)) throw InputError(why);
  PointCloudFilterReport r;
  r.input_points = points.size();
  std::vector<FusedPoint> out = RemoveStatisticalOutliers(points, options.sor_mean_k, options.sor_stddev_mul);
  r.after_outlier_removal = out.size();
  out = VoxelGridDownsample(out, options.voxel_size);
  r.after_voxel_grid = out.size();
  r.normals_estimated = EstimateNormals(&out, options.normal_k, options.recompute_normals, options.viewpoint);
  if (report) *report = r;
  return out;
}

}  // namespace dnd
