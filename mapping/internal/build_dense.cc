#include "mapping/internal/build_dense.h"

#include <algorithm>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "core/depth_io.h"
#include "core/error.h"
#include "core/timer.h"
#include "datasets/kapture.h"

#include "mapping/internal/build_features.h"
#include "mapping/internal/mvs_supervision.h"

namespace dnd::internal {
namespace {

std::vector<DensePoint> ToDense(const std::vector<FusedPoint>& fused) {
  std::vector<DensePoint> dense;
  dense.reserve(fused.size());
  for (const FusedPoint& p : fused) dense.push_back({p.point_in_world, p.normal, p.color, {}});
  return dense;
}

// The MVS depth maps vote on the sparse and the dense points as sensor depth maps
// do (fusion/transient_removal.h): dense evidence where the track test has only
// the sparse points. Removes the transient ones; returns how many of each.
std::pair<int64_t, int64_t> RemoveMvsTransients(const MvsResult& mvs, const TransientTestOptions& options,
                                                MapBundle* map, std::vector<DensePoint>* dense) {
  std::vector<TransientView> views;
  for (const MvsViewResult& v : mvs.views)
    if (!v.depth.empty()) views.push_back(MakeTransientView(v.camera, v.cam_from_world, v.depth, options));
  std::vector<Eigen::Vector3f> positions;
  for (const MapPoint& p : map->points) positions.push_back(p.point_in_world);
  std::vector<char> transient(positions.size(), 0);
  const std::vector<TransientPointVotes> sparse_votes = VoteOnPoints(views, positions, options);
  for (size_t k = 0; k < sparse_votes.size(); ++k) transient[k] = IsTransient(sparse_votes[k], options);
  const int64_t sparse_removed = RemoveMapPoints(transient, map);
  positions.clear();
  for (const DensePoint& p : *dense) positions.push_back(p.point_in_world);
  const std::vector<TransientPointVotes> dense_votes = VoteOnPoints(views, positions, options);
  size_t out = 0;
  for (size_t k = 0; k < dense->size(); ++k)
    if (!IsTransient(dense_votes[k], options)) (*dense)[out++] = std::move((*dense)[k]);
  const int64_t dense_removed = static_cast<int64_t>(dense->size() - out);
  dense->resize(out);
  return {sparse_removed, dense_removed};
}

}  // namespace

// --dense: the sensor depth maps of the database images fused into one cloud.
std::vector<DensePoint> FuseSensorDepth(const MapBundle& map, const std::vector<BuildImage>& images,
                                        const std::vector<int>& bundle_index, const Kapture& kapture,
                                        const MapBuildOptions& options, const fs::path& kapture_dir) {
  std::vector<FusionView> views;
  for (size_t i = 0; i < images.size(); ++i) {
    if (bundle_index[i] < 0) continue;
    const BuildImage& im = images[i];
    FusionView v;
    v.camera = kapture.Sensor(im.camera_id).camera;
    v.cam_from_world = im.cam_from_world;
    v.depth = ReadMappingDepth(im, kapture_dir, options);
    if (v.depth.cols != v.camera.width || v.depth.rows != v.camera.height)
      v.camera = v.camera.Scaled(v.depth.cols, v.depth.rows);
    v.image = ReadImage(im.image_path.string());
    if (v.image.cols != v.camera.width || v.image.rows != v.camera.height) {
      cv::Mat resized;
      cv::resize(v.image, resized, cv::Size(v.camera.width, v.camera.height), 0, 0, cv::INTER_AREA);
      v.image = resized;
    }
    views.push_back(std::move(v));
  }
  DepthFusionOptions fusion = options.dense_fusion;
  fusion.min_depth = std::max(fusion.min_depth, options.depth.min_depth_m);
  if (fusion.max_depth <= 0) fusion.max_depth = options.depth.max_depth_m;
  const DepthFusionResult fused = FuseDepthMaps(views, fusion);
  return ToDense(FilterPointCloud(fused.points, options.dense_filter));
}

// --mvs: CPU PatchMatch over the database images, seeded with the sparse points;
// with `transients`, its depth maps then vote on the points (RemoveMvsTransients).
std::vector<DensePoint> RunMvs(MapBundle* map_ptr, const std::vector<BuildImage>& images,
                               const std::vector<int>& bundle_index, const Kapture& kapture,
                               const fs::path& kapture_dir, const MapBuildOptions& options,
                               MapBuildReport::Transients* transients) {
  const MapBundle& map = *map_ptr;
  std::vector<MvsView> views;
  std::vector<uint32_t> image_of_view;  // MVS view -> index into map.images
  std::vector<int> view_of_image(images.size(), -1);  // index into images -> MVS view
  for (size_t i = 0; i < images.size(); ++i) {
    if (bundle_index[i] < 0) continue;
    view_of_image[i] = static_cast<int>(views.size());
    image_of_view.push_back(static_cast<uint32_t>(bundle_index[i]));
    const MapImage& mi = map.images[bundle_index[i]];
    MvsView v;
    v.name = mi.name;
    v.image = ReadImage(images[i].image_path.string());
    v.camera = map.cameras.at(mi.camera_id);
    v.cam_from_world = mi.cam_from_world;
    for (size_t k = 0; k < mi.point_ids.size(); ++k)
      if (mi.point_ids[k] >= 0) {
        v.points_in_world.push_back(map.points[mi.point_ids[k]].point_in_world.cast<double>());
        v.point_ids.push_back(mi.point_ids[k]);
      }
    views.push_back(std::move(v));
  }
  const MvsResult result = ComputeMvs(views, options.mvs_options);
  if (!options.mvs_depth_out.empty()) WriteMvsDepthKapture(result, view_of_image, images, kapture, kapture_dir, options.mvs_depth_out);
  std::vector<DensePoint> dense = ToDense(result.points);
  for (size_t p = 0; p < dense.size(); ++p) {
    for (int view : result.points[p].views) {
      if (view < 0 || view >= static_cast<int>(image_of_view.size()))
        throw InternalError(fmt::format("MVS point observed by view {} of {}", view, image_of_view.size()));
      dense[p].views.push_back(image_of_view[view]);
    }
    std::sort(dense[p].views.begin(), dense[p].views.end());
  }
  if (transients) {
    Timer timer;
    const auto [sparse_removed, dense_removed] = RemoveMvsTransients(result, options.transients, map_ptr, &dense);
    transients->sparse_removed += sparse_removed;
    transients->dense_removed += dense_removed;
    transients->mvs_sparse_removed = sparse_removed;
    transients->seconds += timer.ElapsedMs() / 1000.0;
  }
  return dense;
}

}  // namespace dnd::internal
