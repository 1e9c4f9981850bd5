#pragma once
// dnd map's dense clouds: sensor depth fused (--dense) or CPU MVS (--mvs).
#include <vector>

#include "datasets/kapture.h"
#include "mapping/internal/build_image.h"

namespace dnd::internal {

// --dense: the sensor depth maps of the database images fused into one cloud.
std::vector<DensePoint> FuseSensorDepth(const MapBundle& map, const std::vector<BuildImage>& images,
                                        const std::vector<int>& bundle_index, const Kapture& kapture,
                                        const MapBuildOptions& options, const fs::path& kapture_dir);

// --mvs: CPU PatchMatch over the database images, seeded with the sparse points;
// with `transients`, its depth maps then vote on the points (RemoveMvsTransients);
// with options.mvs_depth_out, they are also written there (WriteMvsDepthKapture).
std::vector<DensePoint> RunMvs(MapBundle* map_ptr, const std::vector<BuildImage>& images,
                               const std::vector<int>& bundle_index, const Kapture& kapture,
                               const fs::path& kapture_dir, const MapBuildOptions& options,
                               MapBuildReport::Transients* transients);

}  // namespace dnd::internal
