// People walk through a synthetic venue's mapping run that comes without person
// masks, and the map is built from the images alone (--source sfm, COLMAP's
// point_triangulator with the known poses). The track test
// (mapping/track_transients.h) must leave no points floating in the hall's free
// space, off every static surface, where a query camera would see them in front of
// the walls; the same build without the test must hold them (so that the check can
// fail), and the surfaces themselves must stay. At one frame per second COLMAP
// triangulates next to nothing of the two people walking through (they move 1.4 m
// between frames); what floats there are matches that met off every surface, 13 of
// 1,859 points, and they cost the prior its ghosts (B near_25 0.0014 -> 0.0003 at
// the GT query poses, docs/mapping.md).
#include <cstdio>

#include <gtest/gtest.h>

#include "core/fs.h"
#include "datasets/kapture.h"
#include "datasets/synth_venue.h"
#include "mapping/build_map.h"
#include "mapping/surface_distance.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

bool ColmapAvailable() { return test::RunCommand("QT_QPA_PLATFORM=offscreen colmap help > /dev/null 2>&1") == 0; }

struct PointCensus {
  int64_t floating = 0;    // in the hall, off every surface by > 20 % of the range and 0.25 m
  int64_t on_surface = 0;  // within 5 cm of a static surface
  int64_t on_people = 0;   // observed inside the GT person masks (at least half of the observations)
};

PointCensus Count(const MapBundle& map, const AnalyticScene& scene, const nlohmann::json& hall,
                  const fs::path& gt_masks) {
  const Eigen::Vector3d lo(hall["min"][0], hall["min"][1], hall["min"][2]);
  const Eigen::Vector3d hi(hall["max"][0], hall["max"][1], hall["max"][2]);
  std::vector<double> range(map.points.size(), 1e9);
  std::vector<int> observations(map.points.size(), 0), in_mask(map.points.size(), 0);
  for (const MapImage& image : map.images) {
    const cv::Mat mask = ReadMaskIfPresent(gt_masks, image.name);
    for (size_t k = 0; k < image.point_ids.size(); ++k) {
      const int32_t id = image.point_ids[k];
      if (id < 0) continue;
      range[id] = std::min(
          range[id], (CameraCenterInWorld(image.cam_from_world) - map.points[id].point_in_world.cast<double>()).norm());
      ++observations[id];
      if (mask.empty()) continue;
      const int x = std::clamp(static_cast<int>(std::lround(image.keypoints[k].pt.x)), 0, mask.cols - 1);
      const int y = std::clamp(static_cast<int>(std::lround(image.keypoints[k].pt.y)), 0, mask.rows - 1);
      in_mask[id] += mask.at<uint16_t>(y, x) > 0;
    }
  }
  PointCensus census;
  for (size_t p = 0; p < map.points.size(); ++p) {
    const Eigen::Vector3d x = map.points[p].point_in_world.cast<double>();
    const double d = scene.DistanceToSurface(x);
    const bool inside = (x.array() > lo.array()).all() && (x.array() < hi.array()).all();
    census.floating += inside && d > std::max(0.25, 0.2 * range[p]);
    census.on_surface += d < 0.05;
    census.on_people += observations[p] > 0 && 2 * in_mask[p] >= observations[p];
  }
  return census;
}

TEST(SfmTransientVenue, PointsFloatingInFreeSpaceAreRemovedWithoutMasks) {
  if (!ColmapAvailable()) GTEST_SKIP() << "colmap is not installed; skipping";
  const fs::path dir = test::MakeTempDir("dnd_sfm_transient_venue");
  SynthOptions synth;
  synth.preset = SynthPreset::kTiny;
  synth.seed = 1;  // two people walk through its mapping run
  GenerateSyntheticVenue(synth, dir / "ds");
  const fs::path mapping_dir = dir / "ds" / "mapping";
  // The GT masks go aside (to count the people's points): the map is built from a
  // recording without them, as a real one comes.
  const fs::path gt_masks = dir / "gt";
  fs::create_directories(gt_masks);
  fs::rename(mapping_dir / "masks", gt_masks / "masks");
  const AnalyticScene scene = AnalyticScene::Load(dir / "ds" / "scene.json");
  const nlohmann::json hall = nlohmann::json::parse(ReadTextFile(dir / "ds" / "scene.json"))["hall"];

  MapBuildOptions options;
  options.source = MapSource::kSfm;
  options.progress = false;
  options.threads = 2;
  MapBuildReport report;
  const MapBundle map = BuildMap(mapping_dir, options, &report);
  std::printf("%s", report.Summary().c_str());
  options.remove_transients = false;
  MapBuildReport kept_report;
  const MapBundle kept = BuildMap(mapping_dir, options, &kept_report);

  const PointCensus with_test = Count(map, scene, hall, gt_masks);
  const PointCensus without_test = Count(kept, scene, hall, gt_masks);
  std::printf(
      "floating in free space: %lld of %zu with the test, %lld of %zu without; on surfaces %lld / %lld; "
      "on people %lld / %lld\n",
      static_cast<long long>(with_test.floating), map.points.size(), static_cast<long long>(without_test.floating),
      kept.points.size(), static_cast<long long>(with_test.on_surface), static_cast<long long>(without_test.on_surface),
      static_cast<long long>(with_test.on_people), static_cast<long long>(without_test.on_people));
  // Measured (COLMAP's matching varies a little from run to run): 12-13 of
  // 1,859-1,862 without the test, 0 with it; 1,250-1,271 points on surfaces either way.
  ASSERT_GE(without_test.floating, 6);
  EXPECT_LE(with_test.floating, without_test.floating / 4);
  EXPECT_LE(with_test.on_people, without_test.on_people);
  EXPECT_GT(with_test.on_surface, without_test.on_surface * 98 / 100);
  EXPECT_LT(map.points.size(), kept.points.size());

  // The report and the manifest say what the test removed; without it, nothing.
  ASSERT_TRUE(report.transients.tracks_ran);
  EXPECT_FALSE(report.transients.ran) << "no mover masks: the venue segmenter must not train on an SfM map";
  EXPECT_GT(report.transients.sparse_removed, 0);
  EXPECT_EQ(report.transients.points_tested,
            static_cast<int64_t>(map.points.size()) + report.transients.sparse_removed);
  const fs::path bundle = dir / "map";
  map.Save(bundle);
  const nlohmann::json manifest = nlohmann::json::parse(ReadTextFile(bundle / "manifest.json"));
  EXPECT_EQ(manifest["build"]["transients"]["test"], "tracks");
  EXPECT_EQ(manifest["build"]["transients"]["sparse_points_removed"].get<int64_t>(), report.transients.sparse_removed);
  EXPECT_FALSE(kept_report.transients.tracks_ran);
  EXPECT_FALSE(kept_report.ToJson().contains("transients"));
}

}  // namespace
}  // namespace dnd
