// dnd map's flags (tools/map_cli.h) as they reach MapBuildOptions: the known-pose
// refinement and its priors, and its refusal where there are no known poses to refine.
#include <gtest/gtest.h>

#include "core/error.h"
#include "tools/map_cli.h"

namespace dnd {
namespace {

TEST(MapFlags, RefineKnownPosesReachesTheBuildWithItsOwnPriors) {
  MapFlags flags;
  flags.source = "sfm";
  EXPECT_FALSE(MapBuildOptionsFrom(flags).refine_known_poses);  // off by default
  flags.refine_known_poses = true;
  flags.refine_position_sigma = 0.004;
  flags.refine_orientation_sigma = 2.0;
  const MapBuildOptions options = MapBuildOptionsFrom(flags);
  EXPECT_TRUE(options.refine_known_poses);
  EXPECT_DOUBLE_EQ(options.known_pose_refinement.position_sigma_m, 0.004);
  EXPECT_DOUBLE_EQ(options.known_pose_refinement.orientation_sigma_deg, 2.0);
  // --poses unknown's own adjustment keeps its sigma.
  EXPECT_DOUBLE_EQ(options.prior_ba.adjustment.position_sigma_m, PriorBundleAdjustmentOptions{}.position_sigma_m);
}

TEST(MapFlags, RefineKnownPosesIsRefusedWithoutKnownSfmPoses) {
  for (const auto& [source, poses] : {std::pair<std::string, std::string>{"depth", "auto"}, {"sfm", "unknown"}}) {
    MapFlags flags;
    flags.source = source;
    flags.poses = poses;
    flags.refine_known_poses = true;
    try {
      MapBuildOptionsFrom(flags);
      ADD_FAILURE() << source << " " << poses << " was accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("--refine-known-poses"), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace dnd
