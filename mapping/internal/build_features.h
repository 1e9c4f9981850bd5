#pragma once
// dnd map's feature extraction and depth lifting per database image, and the
// camera conversions the SfM path shares.
#include <vector>

#include <opencv2/core.hpp>

#include "core/camera.h"
#include "mapping/internal/build_image.h"

namespace dnd::internal {

// The PINHOLE camera COLMAP sees for a (possibly distorted) dnd camera: same linear
// part, no distortion. Keypoints are moved into it through the camera model.
Camera PinholeFor(const Camera& camera);

cv::KeyPoint UndistortKeypoint(const cv::KeyPoint& kp, const Camera& camera, const Camera& pinhole);

// The sensor depth of `im` for --dense fusion, with the readings inside its person
// mask (grown) set to 0 when options.person_masks is on and the mask file exists.
cv::Mat ReadMappingDepth(const BuildImage& im, const fs::path& kapture_dir, const MapBuildOptions& options);

void ExtractFeatures(std::vector<BuildImage>* images, const Kapture& kapture, bool lift,
                     const MapBuildOptions& options);

}  // namespace dnd::internal
