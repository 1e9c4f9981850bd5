#include <gtest/gtest.h>

#include <fstream>

#include "core/fs.h"
#include "depth/people/person_segmenter.h"
#include "mapping/map_bundle.h"
#include "query/query_pipeline.h"

namespace dnd {
namespace {

double Verification(const QueryPipelineOptions& options) {
  return options.depth.completion.people.verification.min_inconsistent;
}

MapBundle BundleFrom(const std::string& source) {
  MapBundle map;
  map.info["source"] = source;
  return map;
}

TEST(VenueModels, MapsFromImagesAloneVerifyTheShippedSegmentersPeople) {
  const ScopedTempDir dir("dnd_venue_models");
  const QueryPipelineOptions defaults;
  EXPECT_EQ(Verification(WithVenueModels(defaults, BundleFrom("sfm"), dir.path())), defaults.image_only_verify_masks);
  EXPECT_EQ(Verification(WithVenueModels(defaults, BundleFrom("depth"), dir.path())), 0.0)
      << "a depth map's venue decided its segmenter against its mover masks";

  QueryPipelineOptions explicit_off = defaults;  // --verify-masks 0
  explicit_off.image_only_verify_masks = -1;
  EXPECT_EQ(Verification(WithVenueModels(explicit_off, BundleFrom("sfm"), dir.path())), 0.0);

  QueryPipelineOptions stricter = defaults;  // --verify-masks 0.35 on an image-only map stays 0.35
  stricter.depth.completion.people.verification.min_inconsistent = 0.35;
  EXPECT_EQ(Verification(WithVenueModels(stricter, BundleFrom("sfm"), dir.path())), 0.35);

  QueryPipelineOptions own_segmenter = defaults;  // --segmenter X: the caller's model, not the shipped one
  own_segmenter.depth.segmenter.model_path = "elsewhere/person_segmenter.pt";
  EXPECT_EQ(Verification(WithVenueModels(own_segmenter, BundleFrom("sfm"), dir.path())), 0.0);

  // The map's own segmenter (trained by dnd map) is used, and then no verification.
  std::ofstream(dir.path() / kVenueSegmenterFile) << "not read here";
  const QueryPipelineOptions with_venue = WithVenueModels(defaults, BundleFrom("sfm"), dir.path());
  EXPECT_EQ(with_venue.depth.segmenter.model_path, (dir.path() / kVenueSegmenterFile).string());
  EXPECT_EQ(Verification(with_venue), 0.0);
}

}  // namespace
}  // namespace dnd
