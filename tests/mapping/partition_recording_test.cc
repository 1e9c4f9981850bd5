// The spatial split of a posed recording (mapping/partition_recording.h): every
// image owned once, overlaps exactly as configured, balanced, deterministic, and
// refusals for splits that cannot be built.
#include <algorithm>
#include <cmath>
#include <set>

#include <gtest/gtest.h>

#include "core/error.h"
#include "mapping/partition_recording.h"

namespace dnd {
namespace {

// A loop round a 10 m x 4 m hall at 1.5 m height, one camera every 0.25 m (112).
std::vector<Eigen::Vector3d> HallLoop() {
  std::vector<Eigen::Vector3d> c;
  for (double x = 0; x < 10; x += 0.25) c.emplace_back(x, 0, 1.5);
  for (double y = 0; y < 4; y += 0.25) c.emplace_back(10, y, 1.5);
  for (double x = 10; x > 0; x -= 0.25) c.emplace_back(x, 4, 1.5);
  for (double y = 4; y > 0; y -= 0.25) c.emplace_back(0, y, 1.5);
  return c;
}

TEST(PartitionRecording, EveryImageOwnedOnceAndOverlapAsConfigured) {
  const std::vector<Eigen::Vector3d> centres = HallLoop();
  PartitionOptions options;
  options.partitions = 4;
  options.overlap_m = 1.0;
  const std::vector<RecordingPartition> parts = PartitionRecording(centres, options);
  ASSERT_EQ(parts.size(), 4u);
  std::vector<int> owners(centres.size(), 0), memberships(centres.size(), 0);
  for (const RecordingPartition& p : parts) {
    // Balanced cores: n / K each, within one image.
    EXPECT_NEAR(static_cast<double>(p.core.size()), centres.size() / 4.0, 1.0) << "part " << p.index;
    for (int i : p.core) {
      ++owners[i];
      EXPECT_TRUE(p.core_cell.contains(centres[i])) << "core image " << i << " outside its cell";
    }
    const std::set<int> members(p.images.begin(), p.images.end());
    for (int i : p.images) ++memberships[i];
    for (size_t i = 0; i < centres.size(); ++i) {
      // Exactly the cameras within the overlap distance of the core cell are members.
      const double d = p.core_cell.exteriorDistance(centres[i]);
      EXPECT_EQ(members.count(static_cast<int>(i)) > 0, d <= options.overlap_m) << "image " << i << " at " << d;
    }
    EXPECT_TRUE(std::is_sorted(p.images.begin(), p.images.end()));
    EXPECT_GT(p.images.size(), p.core.size()) << "a 1 m overlap adds the neighbours' border cameras";
  }
  for (size_t i = 0; i < centres.size(); ++i) {
    EXPECT_EQ(owners[i], 1) << "image " << i;
    EXPECT_GE(memberships[i], 1) << "image " << i;
  }
  // The first cut is across the hall's length (x spreads 10 m, y 4 m), at its middle.
  EXPECT_DOUBLE_EQ(parts[1].core_cell.max().x(), parts[2].core_cell.min().x());
  EXPECT_NEAR(parts[2].core_cell.min().x(), 5.0, 0.3);
}

TEST(PartitionRecording, ZeroOverlapIsADisjointSplitAndTheSplitIsDeterministic) {
  const std::vector<Eigen::Vector3d> centres = HallLoop();
  PartitionOptions options;
  options.partitions = 3;
  options.overlap_m = 0.0;
  const auto a = PartitionRecording(centres, options);
  const auto b = PartitionRecording(centres, options);
  ASSERT_EQ(a.size(), 3u);
  size_t total = 0;
  for (size_t p = 0; p < a.size(); ++p) {
    EXPECT_EQ(a[p].images, a[p].core) << "no overlap: a part is its core";
    EXPECT_EQ(a[p].images, b[p].images);
    EXPECT_EQ(a[p].core, b[p].core);
    total += a[p].images.size();
  }
  EXPECT_EQ(total, centres.size());
}

TEST(PartitionRecording, TargetImagesPerPartitionSetsK) {
  PartitionOptions options;
  options.images_per_partition = 30;  // 112 images -> 4 parts
  EXPECT_EQ(PartitionRecording(HallLoop(), options).size(), 4u);
  options.images_per_partition = 200;
  EXPECT_EQ(PartitionRecording(HallLoop(), options).size(), 1u);
}

TEST(PartitionRecording, RefusesSplitsThatCannotBeBuilt) {
  const std::vector<Eigen::Vector3d> five = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {3, 0, 0}, {4, 0, 0}};
  PartitionOptions options;
  options.partitions = 6;  // more partitions than images
  EXPECT_THROW(PartitionRecording(five, options), InputError);
  options.partitions = 2;
  options.overlap_m = 0.0;
  options.min_images = 3;  // 5 images into 2 disjoint parts: one has 2
  EXPECT_THROW(PartitionRecording(five, options), InputError);
  options.overlap_m = 1.0;  // the neighbour across the cut joins it
  EXPECT_NO_THROW(PartitionRecording(five, options));
  options.partitions = 0;  // neither K nor a target size
  EXPECT_THROW(PartitionRecording(five, options), InputError);
  options.partitions = 2;
  options.overlap_m = -1.0;
  EXPECT_THROW(PartitionRecording(five, options), InputError);
  options.overlap_m = 1.0;
  std::vector<Eigen::Vector3d> bad = five;
  bad[2].x() = std::nan("");
  EXPECT_THROW(PartitionRecording(bad, options), InputError);
}

}  // namespace
}  // namespace dnd
