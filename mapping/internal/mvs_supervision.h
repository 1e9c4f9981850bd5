#pragma once
// dnd map --source sfm --mvs: the MVS depth maps written as a kapture, so that they
// supervise the venue's completion network (tools/venue_training.h) as a recording's
// sensor depth does where it has one.
#include <vector>

#include "datasets/kapture.h"
#include "mapping/internal/build_image.h"
#include "mapping/mvs.h"

namespace dnd::internal {

// Writes a kapture at `dir` that a training run reads like a recording with depth:
// for every image with an MVS view (`view_of_image[i]`, -1 = none) its camera record,
// its pose as the map has it (the view's; so maps built at unknown poses train too), the image itself (a symbolic link to the recording's file), the
// recording's masks folder (linked, when `kapture_dir` has one) and a depth record:
// the view's geometrically consistent depth, carried from its undistorted working
// camera to the image's own camera model by nearest sampling (z-depth is the same
// along a ray in both, so values are copied unchanged; 0 = no depth there), at the
// working view's resolution where that is smaller (the depth sensor's camera is the
// image's scaled to it; readers take the depth sensor's size).
// Throws InternalError when view indices do not match the images or the views of one
// camera differ in working size.
void WriteMvsDepthKapture(const MvsResult& mvs, const std::vector<int>& view_of_image,
                          const std::vector<BuildImage>& images, const Kapture& kapture,
                          const fs::path& kapture_dir, const fs::path& dir);

}  // namespace dnd::internal
