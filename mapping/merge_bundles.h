#pragma once
// Merging the map bundles of a partitioned build (mapping/partition_recording.h)
// into one bundle (`dnd map-merge`). The parts overlap: an image near a cut was
// built in two (or more) parts, and so were the points and surfaces it sees.
//  - Images: each mapping image once, from the part that owns it (the one whose
//    manifest lists it in "partition"."core_images"; else the first part that has
//    it), in capture order when the parts record it ("partition"."capture_index").
//  - Sparse points: the copies of one image in several parts have the same
//    keypoints (the extractor is deterministic), so a keypoint observing point a in
//    one part and point b in another says that a and b are one point: the points
//    are joined through every shared image (union-find) and each joined point is
//    stored once, at the mean of its copies weighted by their track lengths, with
//    the track its kept images observe. A point that no kept image observes (only
//    another part's copy of an image did) is dropped.
//  - Dense cloud: each cell of `dense_cell_m` is taken from the one part with the
//    most points in it (ties: the lower part), so that a surface seen from both
//    sides of a cut is stored once, not as two interleaved copies. Observing image
//    indices are renumbered into the merged images.
//  - Mover masks: each kept image's, from its owner's bundle folder.
//  - The floor and ceiling planes are fitted again on the merged cloud.
// The retrieval index is the caller's (localize/ sits above mapping/): the merged
// bundle has none until BuildRetrievalIndex runs on it.
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "mapping/map_bundle.h"

namespace dnd {

struct MapMergeOptions {
  double dense_cell_m = 0.32;  // metres: the dense dedupe's cell (the depth prior's block size)
  bool Check(std::string* why) const;
};

struct MapMergeReport {
  int parts = 0;
  int images_in = 0;              // database images over all parts
  int images = 0;                 // in the merged bundle
  int duplicate_images = 0;       // copies of an image dropped (images_in - images)
  int64_t points_in = 0;          // sparse points over all parts
  int64_t points = 0;             // in the merged bundle
  int64_t points_joined = 0;      // copies folded into another part's copy of the same point
  int64_t points_unobserved = 0;  // dropped: no kept image observes them
  int64_t dense_in = 0, dense = 0, dense_duplicates = 0;
  int keypoint_mismatches = 0;  // shared images whose copies' keypoints differ (not joined through)
  double seconds = 0.0;
  std::string Summary() const;  // one line
  nlohmann::json ToJson() const;
};

// Loads the bundles in `part_dirs` (in partition order) and merges them. The merged
// bundle's info is the first part's (source, poses, options) without its
// "partition", "build" and "timings_s", plus "partitions" (each part's index, image
// and point counts and build timings), "merge" (the report) and the refitted planes.
// Throws InputError naming the bundle when there are no parts, when a bundle cannot
// be loaded, or when the parts cannot be one map: the same camera id with other
// intrinsics, other feature options (their descriptors would not match), another
// source or pose origin, another bundle version, or one image owned by two parts.
MapBundle MergeMapBundles(const std::vector<fs::path>& part_dirs, const MapMergeOptions& options = {},
                          MapMergeReport* report = nullptr);

}  // namespace dnd
