// `dnd map --source sfm --poses unknown` on the synthetic venue (`tiny` seed 7, 40
// mapping frames of a loop, 320x240), the target: after the alignment to the
// known camera positions, every registered camera centre within 2 cm of GT, with
// most of the frames registered. The pipeline: all 780 pairs (exhaustive_up_to),
// COLMAP's mapper, the pose RANSAC similarity, then the bundle adjustment with the
// known positions as priors (mapping/prior_bundle_adjustment.h). COLMAP's model on
// its own is bent (tens of centimetres after the best similarity, docs/mapping.md).
// Runs differ: COLMAP's worker threads seed their RANSAC from the clock
// (util/random.cc: a thread-local PRNG that no --random_seed reaches), so the
// verified pairs and the model vary a little from run to run. Six runs here: five
// with 40 of 40 registered and every rotation within 0.4 deg, one (a CI run) with
// 39 of 40, centres within 0.78 cm and three rotations of 1.2-1.9 deg.
#include <algorithm>
#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>

#include "datasets/kapture.h"
#include "datasets/synth_venue.h"
#include "mapping/build_map.h"
#include "mapping/camera_error.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

TEST(UnknownPosesVenue, TinySeed7CentresWithin2cmOfGt) {
  if (test::RunCommand("QT_QPA_PLATFORM=offscreen colmap help > /dev/null 2>&1") != 0)
    GTEST_SKIP() << "colmap is not installed; skipping";
  const fs::path dir = test::MakeTempDir("dnd_unknown_poses_venue");
  SynthOptions synth;
  synth.preset = SynthPreset::kTiny;
  synth.seed = 7;
  GenerateSyntheticVenue(synth, dir / "ds");

  MapBuildOptions o;
  o.source = MapSource::kSfm;
  o.poses = MapPoses::kUnknown;
  o.progress = false;
  o.threads = 1;
  MapBuildReport report;
  const MapBundle map = BuildMap(dir / "ds" / "mapping", o, &report);
  std::printf("%s", report.Summary().c_str());

  const Kapture gt = ReadKapture(dir / "ds" / "mapping");
  const MapCameraEvaluation ev = EvaluateMapCameras(map, gt, o.prior_ba.prior_stride);
  std::printf("%s", ev.Summary().c_str());
  EXPECT_EQ(ev.reference_images, 40);
  EXPECT_GE(ev.all.count, 36);  // >= 90 % registered (40 of 40 measured)
  for (const MapCameraError& c : ev.cameras) {
    EXPECT_LT(c.centre_error_m, 0.02) << c.name;
    EXPECT_LT(c.rotation_error_deg, 2.5) << c.name;  // a wrong registration is tens of degrees off
  }
  EXPECT_LT(ev.all.rms_centre_m, 0.01);
}

}  // namespace
}  // namespace dnd
