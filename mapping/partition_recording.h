#pragma once
// Splitting a mapping recording with known poses into overlapping spatial
// partitions (issue 22: partitioned venue mapping), each then built as a map of its
// own (MapBuildOptions::only_images) and merged (mapping/merge_bundles.h).
//
// The camera centres are cut by recursive bisection, each cut across the axis along
// which the centres of the cell spread most (a hall splits along its length, a
// building with several floors first by floor), at the count that gives each side
// its share of the partitions, so that the K cores hold n/K images each (+-1). The
// core cells tile all of space (the outer ones are unbounded). A partition holds
// its core images plus every image whose camera centre lies within `overlap_m` of
// its core cell: those overlap images, built on both sides, are what lets the merge
// join the tracks and the dense surfaces that cross a cut, and give the transient
// test and the depth fusion their neighbouring views at the border.
//
// Recordings without poses would be clustered on their retrieval graph instead;
// that is not built (`dnd map --partitions` refuses --poses unknown).
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace dnd {

struct PartitionOptions {
  int partitions = 0;            // K; 0 = from images_per_partition
  int images_per_partition = 0;  // target core images per partition: K = ceil(n / this); used when partitions is 0
  double overlap_m = 2.0;        // metres: cameras this close to a core cell join its partition
  int min_images = 3;            // a partition with fewer images (core + overlap) cannot be built
  bool Check(std::string* why) const;
};

struct RecordingPartition {
  int index = 0;
  Eigen::AlignedBox3d core_cell;  // the core's cell of space; unbounded sides are +-infinity
  std::vector<int> core;          // indices of the images this partition owns, ascending
  std::vector<int> images;        // core + overlap, ascending
};

// The partitions of the images whose camera centres (world frame, metres) are
// given, in input order. Every image is in exactly one core and in at least one
// partition. Deterministic: the same centres and options give the same split.
// Throws InputError when the options fail Check, when K is larger than the number
// of images, or when a partition would have fewer than options.min_images images.
std::vector<RecordingPartition> PartitionRecording(const std::vector<Eigen::Vector3d>& camera_centres,
                                                   const PartitionOptions& options);

}  // namespace dnd
