// People walk through a synthetic venue's mapping run that comes without person
// masks, as a real recording does: the map built with the transient test must not
// hold them (sparse and dense), its mover masks must find them, and the same build
// without the test must hold them (so that the first check can fail).
#include <cstdio>

#include <gtest/gtest.h>

#include "datasets/kapture.h"
#include "datasets/synth/person_points.h"
#include "datasets/synth_venue.h"
#include "mapping/build_map.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

struct Ghosts {
  int64_t sparse = 0, dense = 0;
};

// A map point is on a person when some mapping view sees it inside that view's GT
// person mask at the GT depth there (GtPersonPoints).
Ghosts CountPointsOnPeople(const MapBundle& map, const fs::path& mapping_dir, const fs::path& masks_root) {
  const GtPersonPoints people(mapping_dir, masks_root);
  auto on_person = [&](const Eigen::Vector3f& point) {
    // The floor under a person's feet has the feet's depth: not a person point
    // (the venue's floor is z = 0, z up).
    return point.z() >= 0.1f && people.PersonAt(point.cast<double>()) != 0;
  };
  Ghosts ghosts;
  for (const MapPoint& p : map.points) ghosts.sparse += on_person(p.point_in_world);
  for (const DensePoint& p : map.dense) ghosts.dense += on_person(p.point_in_world);
  return ghosts;
}

TEST(TransientVenue, MappingRunPeopleWithoutMasksLeaveNoPoints) {
  const fs::path dir = test::MakeTempDir("dnd_transient_venue");
  SynthOptions synth;
  synth.preset = SynthPreset::kTiny;
  synth.seed = 3;
  synth.mapping_people = 10;  // a crowded mapping run: the tiny preset's 2 would leave little to find
  GenerateSyntheticVenue(synth, dir / "ds");
  const fs::path mapping_dir = dir / "ds" / "mapping";
  // The GT masks go aside: the map is built from a recording without them.
  const fs::path gt_masks = dir / "gt";
  fs::create_directories(gt_masks);
  fs::rename(mapping_dir / "masks", gt_masks / "masks");
  const Kapture mapping = ReadKapture(mapping_dir);

  MapBuildOptions options;
  options.progress = false;
  options.dense = true;
  options.features.max_features = 2000;
  MapBuildReport report;
  const MapBundle map = BuildMap(mapping_dir, options, &report);
  std::printf("%s", report.Summary().c_str());
  ASSERT_TRUE(report.transients.ran);

  options.remove_transients = false;
  MapBuildReport kept_report;
  const MapBundle kept = BuildMap(mapping_dir, options, &kept_report);

  const Ghosts with_test = CountPointsOnPeople(map, mapping_dir, gt_masks);
  const Ghosts without_test = CountPointsOnPeople(kept, mapping_dir, gt_masks);
  std::printf("points on people: with the test %lld sparse of %zu, %lld dense of %zu; without %lld of %zu, %lld of %zu\n",
              static_cast<long long>(with_test.sparse), map.points.size(), static_cast<long long>(with_test.dense),
              map.dense.size(), static_cast<long long>(without_test.sparse), kept.points.size(),
              static_cast<long long>(without_test.dense), kept.dense.size());
  ASSERT_GT(without_test.sparse, 50);
  ASSERT_GT(without_test.dense, 500);
  EXPECT_LE(with_test.sparse, without_test.sparse / 20);
  EXPECT_LE(with_test.dense, without_test.dense / 20);
  // The venue itself stays: the test removes people, not the hall.
  EXPECT_GT(map.points.size(), (kept.points.size() - without_test.sparse) * 95 / 100);
  EXPECT_GT(map.dense.size(), (kept.dense.size() - without_test.dense) * 95 / 100);

  // The mover masks find the people's pixels (where the depth saw them) and little else.
  int64_t person = 0, person_found = 0, background = 0, background_marked = 0;
  std::map<std::string, cv::Mat> movers(map.mover_masks.begin(), map.mover_masks.end());
  for (const KaptureRecord& r : mapping.records_camera) {
    const cv::Mat gt = ReadMaskIfPresent(gt_masks, r.path);
    if (gt.empty()) continue;
    const auto it = movers.find(r.path);
    const cv::Mat found = it == movers.end() ? cv::Mat::zeros(gt.size(), CV_16UC1) : it->second;
    ASSERT_EQ(found.size(), gt.size()) << r.path;
    for (int y = 0; y < gt.rows; ++y)
      for (int x = 0; x < gt.cols; ++x) {
        const bool is_person = gt.at<uint16_t>(y, x) > 0, marked = found.at<uint16_t>(y, x) > 0;
        (is_person ? person : background) += 1;
        (is_person ? person_found : background_marked) += marked;
      }
  }
  ASSERT_GT(person, 0);
  const double recall = static_cast<double>(person_found) / person;
  const double false_alarm = static_cast<double>(background_marked) / background;
  std::printf("mover masks: %.3f of the person pixels, %.4f of the rest\n", recall, false_alarm);
  EXPECT_GT(recall, 0.7);
  EXPECT_LT(false_alarm, 0.02);

  // The manifest records what each test removed, and the masks are in the bundle.
  const fs::path bundle = dir / "map";
  MapBundle saved = map;
  saved.Save(bundle);
  const nlohmann::json manifest = nlohmann::json::parse(ReadTextFile(bundle / "manifest.json"));
  ASSERT_TRUE(manifest["build"].contains("transients"));
  EXPECT_EQ(manifest["build"]["transients"]["sparse_points_removed"].get<int64_t>(), report.transients.sparse_removed);
  EXPECT_GT(report.transients.sparse_removed + report.transients.keypoints_unlifted, 0);
  ASSERT_FALSE(map.mover_masks.empty());
  EXPECT_FALSE(ReadMaskIfPresent(bundle, map.mover_masks.front().first).empty());
}

}  // namespace
}  // namespace dnd
