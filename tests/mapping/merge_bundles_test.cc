// Merging the parts of a partitioned build (mapping/merge_bundles.h) on the tiny
// synthetic venue: the K = 2 parts of its mapping run, built as dnd map builds them,
// merge into a bundle with each image once, about the single build's points, its
// dense cloud without the overlap's second copy, and a bundle that saves and loads;
// parts that are the whole recording merge into exactly the single build; parts
// that are not one recording are refused.
#include <algorithm>
#include <cstdio>
#include <set>

#include <gtest/gtest.h>

#include "core/error.h"
#include "datasets/kapture.h"
#include "datasets/synth_venue.h"
#include "mapping/build_map.h"
#include "mapping/merge_bundles.h"
#include "mapping/partition_recording.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

class MergeBundles : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(test::MakeTempDir("dnd_merge_bundles"));
    SynthOptions synth;
    synth.preset = SynthPreset::kTiny;
    synth.seed = 7;
    GenerateSyntheticVenue(synth, *dir_ / "ds");
    options_ = new MapBuildOptions;
    options_->progress = false;
    options_->dense = true;
  }
  // The single build, made when a test first needs it (each test runs in a process of its own).
  static const MapBundle& Single() {
    if (!single_) single_ = new MapBundle(BuildMap(Mapping(), *options_));
    return *single_;
  }
  static void TearDownTestSuite() {
    delete single_;
    delete options_;
    std::error_code ec;
    fs::remove_all(*dir_, ec);
    delete dir_;
  }
  static fs::path Mapping() { return *dir_ / "ds" / "mapping"; }

  // Builds the parts of `split` (image indices into the capture order) into dir/<tag>_<i>.
  static std::vector<fs::path> BuildParts(const std::vector<RecordingPartition>& split, const std::string& tag,
                                          bool dense = true) {
    const Kapture kapture = ReadKapture(Mapping());
    std::vector<std::string> names;
    for (const KaptureRecord& r : kapture.records_camera) names.push_back(r.path);
    std::vector<fs::path> dirs;
    for (const RecordingPartition& p : split) {
      MapBuildOptions options = *options_;
      options.dense = dense;
      std::vector<std::string> core;
      std::vector<int64_t> capture;
      for (int i : p.images) options.only_images.push_back(names[i]);
      for (int i : p.core) {
        core.push_back(names[i]);
        capture.push_back(i);
      }
      MapBundle part = BuildMap(Mapping(), options);
      part.info["partition"] = {{"index", p.index}, {"core_images", core}, {"capture_index", capture}};
      dirs.push_back(*dir_ / (tag + "_" + std::to_string(p.index)));
      part.Save(dirs.back());
    }
    return dirs;
  }
  static std::vector<Eigen::Vector3d> Centres() {
    const Kapture kapture = ReadKapture(Mapping());
    std::vector<Eigen::Vector3d> centres;
    for (const KaptureRecord& r : kapture.records_camera)
      centres.push_back(kapture.CamFromWorld(r)->Inverse().translation);
    return centres;
  }

  static fs::path* dir_;
  static MapBuildOptions* options_;
  static MapBundle* single_;
};
fs::path* MergeBundles::dir_ = nullptr;
MapBuildOptions* MergeBundles::options_ = nullptr;
MapBundle* MergeBundles::single_ = nullptr;

TEST_F(MergeBundles, TwoPartsMergeIntoAboutTheSingleBuild) {
  PartitionOptions split;
  split.partitions = 2;
  split.overlap_m = 2.0;
  const std::vector<RecordingPartition> partitions = PartitionRecording(Centres(), split);
  const std::vector<fs::path> dirs = BuildParts(partitions, "k2");
  ASSERT_GT(partitions[0].images.size(), partitions[0].core.size()) << "the parts must overlap for this test";
  MapMergeReport report;
  const MapBundle merged = MergeMapBundles(dirs, {}, &report);
  std::printf("%s\nsingle build: %zu points, %zu dense\n", report.Summary().c_str(), Single().points.size(),
              Single().dense.size());

  // The same image set, each image once, in capture order.
  std::vector<std::string> single_names, merged_names;
  for (const MapImage& im : Single().images) single_names.push_back(im.name);
  for (const MapImage& im : merged.images) merged_names.push_back(im.name);
  EXPECT_EQ(merged_names, single_names);
  EXPECT_EQ(report.duplicate_images, report.images_in - static_cast<int>(Single().images.size()));
  EXPECT_GT(report.duplicate_images, 0);

  // The overlap's points are stored once: about the single build's count, far below the parts' sum.
  EXPECT_GT(report.points_joined, 1000);
  EXPECT_NEAR(static_cast<double>(merged.points.size()), static_cast<double>(Single().points.size()),
              0.02 * Single().points.size());
  EXPECT_NEAR(static_cast<double>(merged.dense.size()), static_cast<double>(Single().dense.size()),
              0.15 * Single().dense.size());
  EXPECT_GT(report.dense_duplicates, 50000);
  // Every point is observed by a kept image, and its track is what they observe.
  std::vector<uint32_t> observed(merged.points.size(), 0);
  for (const MapImage& im : merged.images)
    for (int32_t id : im.point_ids)
      if (id >= 0) ++observed[id];
  for (size_t i = 0; i < merged.points.size(); ++i) ASSERT_EQ(observed[i], merged.points[i].track_length) << i;
  EXPECT_EQ(std::count(observed.begin(), observed.end(), 0u), 0);

  // It saves and loads as any bundle, with its partitions, the merge record and the floor.
  const fs::path out = *dir_ / "k2_merged";
  merged.Save(out);
  const MapBundle loaded = MapBundle::Load(out);
  EXPECT_EQ(loaded.points.size(), merged.points.size());
  EXPECT_EQ(loaded.dense.size(), merged.dense.size());
  EXPECT_EQ(loaded.info["partitions"]["count"], 2);
  EXPECT_EQ(loaded.info["merge"]["duplicate_images_removed"], report.duplicate_images);
  ASSERT_TRUE(loaded.floor_in_world);
  EXPECT_NEAR(loaded.floor_in_world->normal().z(), 1.0, 0.01);  // the venue's floor is z = 0, z up
  EXPECT_FALSE(loaded.info.contains("partition"));
}

TEST_F(MergeBundles, PartsHoldingTheWholeRecordingMergeIntoExactlyTheSingleBuild) {
  PartitionOptions split;
  split.partitions = 2;
  split.overlap_m = 100.0;  // every image in both parts: each part is the single build
  const std::vector<fs::path> dirs = BuildParts(PartitionRecording(Centres(), split), "whole");
  MapMergeReport report;
  const MapBundle merged = MergeMapBundles(dirs, {}, &report);
  ASSERT_EQ(merged.points.size(), Single().points.size());
  ASSERT_EQ(merged.dense.size(), Single().dense.size());
  EXPECT_EQ(report.points_joined, static_cast<int64_t>(Single().points.size()));
  EXPECT_EQ(report.dense_duplicates, static_cast<int64_t>(Single().dense.size()));
  // The same points (merged ids follow the images' first observations, so compare as sets).
  auto key = [](const MapPoint& p) {
    return std::make_tuple(p.point_in_world.x(), p.point_in_world.y(), p.point_in_world.z(), p.track_length);
  };
  std::multiset<std::tuple<float, float, float, uint32_t>> a, b;
  for (const MapPoint& p : Single().points) a.insert(key(p));
  for (const MapPoint& p : merged.points) b.insert(key(p));
  EXPECT_TRUE(a == b);
}

TEST_F(MergeBundles, RefusesBundlesThatAreNotOneRecording) {
  PartitionOptions split;
  split.partitions = 2;
  const std::vector<RecordingPartition> partitions = PartitionRecording(Centres(), split);
  const std::vector<fs::path> dirs = BuildParts(partitions, "bad", /*dense=*/false);
  EXPECT_THROW(MergeMapBundles({}), InputError);

  // Another camera under the same id (other intrinsics: another calibration or unit).
  MapBundle other = MapBundle::Load(dirs[1]);
  for (auto& [id, camera] : other.cameras) camera.params[0] *= 1.5;
  other.Save(*dir_ / "bad_camera");
  EXPECT_THROW(MergeMapBundles({dirs[0], *dir_ / "bad_camera"}), InputError);

  // Other feature options: descriptors that would not match.
  other = MapBundle::Load(dirs[1]);
  other.info["options"]["features"]["first_octave"] = 0;
  other.Save(*dir_ / "bad_features");
  EXPECT_THROW(MergeMapBundles({dirs[0], *dir_ / "bad_features"}), InputError);

  // Another source.
  other = MapBundle::Load(dirs[1]);
  other.info["source"] = "sfm";
  other.Save(*dir_ / "bad_source");
  EXPECT_THROW(MergeMapBundles({dirs[0], *dir_ / "bad_source"}), InputError);

  // One image owned by two parts.
  other = MapBundle::Load(dirs[1]);
  other.info["partition"]["core_images"].push_back(MapBundle::Load(dirs[0]).info["partition"]["core_images"][0]);
  other.info["partition"]["capture_index"].push_back(0);
  other.Save(*dir_ / "bad_owner");
  EXPECT_THROW(MergeMapBundles({dirs[0], *dir_ / "bad_owner"}), InputError);

  // A folder that is no bundle.
  EXPECT_THROW(MergeMapBundles({dirs[0], *dir_ / "missing"}), InputError);
  MapMergeOptions options;
  options.dense_cell_m = 0.0;
  EXPECT_THROW(MergeMapBundles(dirs, options), InputError);
}

}  // namespace
}  // namespace dnd
