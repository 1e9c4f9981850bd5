// Real recordings, as a user maps and queries them (../shared/data; skipped when
// absent): the Bonn crowd sample's map/ comes without person masks, and its people
// must not stay in the map; the TUM fr1 static room must not get worse with the
// learned masks than without any.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

std::string Dnd() { return test::DndBinary().string(); }

void RunDnd(const std::string& args) {
  std::string log;
  ASSERT_EQ(test::RunCommand(Dnd() + " " + args, &log), 0) << args << "\n" << test::Tail(log);
}

nlohmann::json EvalDepth(const fs::path& gt, const fs::path& pred) {
  const fs::path json = pred.string() + ".json";
  std::string log;
  EXPECT_EQ(test::RunCommand(Dnd() + " eval depth --gt " + gt.string() + " --pred " + pred.string() + " --json " +
                                 json.string(),
                             &log),
            0)
      << test::Tail(log);
  return nlohmann::json::parse(ReadTextFile(json));
}

TEST(RealRecordings, BonnCrowdMapWithoutMasksHasNoGhosts) {
  const fs::path data = test::SharedDataDir();
  if (data.empty() || !fs::is_directory(data / "bonn_crowd_dev"))
    GTEST_SKIP() << "../shared/data/bonn_crowd_dev is absent (a user's clone has no ../shared)";
  const fs::path bonn = data / "bonn_crowd_dev";
  const fs::path dir = test::MakeTempDir("real_bonn");
  RunDnd("import tum --in " + (bonn / "map").string() + " --out " + (dir / "map_ds").string());
  RunDnd("import tum --in " + (bonn / "query").string() + " --out " + (dir / "q_ds").string() +
      " --query-every 1 --masks " + (bonn / "query" / "masks").string());
  ASSERT_FALSE(fs::exists(dir / "map_ds" / "mapping" / "masks"));
  RunDnd("map --threads 2 --input " + (dir / "map_ds" / "mapping").string() + " --out " + (dir / "map").string());
  const fs::path gt = dir / "q_ds" / "query_gt";
  // Ghosts: the prior at the GT poses, outside the people, more than 25 % too near.
  RunDnd("depth --map " + (dir / "map").string() + " --input " + (dir / "q_ds" / "query").string() + " --poses " +
      (gt / "sensors" / "trajectories.txt").string() + " --method prior --masks none --out " +
      (dir / "prior").string());
  const nlohmann::json prior = EvalDepth(gt, dir / "prior");
  const double ghost_rate = prior["B"]["near_25"].get<double>();
  std::printf("Bonn ghost rate %.4f (prior coverage %.3f)\n", ghost_rate, prior["B"]["coverage"].get<double>());
  EXPECT_LE(ghost_rate, 0.02);  // 0.001 at this change; 0.85 without the transient test
  // The whole query path at default settings.
  RunDnd("query --threads 2 --map " + (dir / "map").string() + " --input " + (dir / "q_ds" / "query").string() +
      " --out " + (dir / "query").string());
  const nlohmann::json query = EvalDepth(gt, dir / "query");
  const double fb = query["F+B"]["abs_rel"].get<double>(), f = query["F"]["abs_rel"].get<double>();
  std::printf("Bonn dnd query: F+B %.4f, F %.4f\n", fb, f);
  // The network (the map's own, trained by dnd map on the recording) against painting
  // people at their ground contact, with the same masks at the same poses.
  RunDnd("depth --map " + (dir / "map").string() + " --input " + (dir / "q_ds" / "query").string() + " --poses " +
      (dir / "query" / "sensors" / "trajectories.txt").string() + " --method ground-contact --out " +
      (dir / "contact").string());
  const nlohmann::json contact = EvalDepth(gt, dir / "contact");
  const double fb_contact = contact["F+B"]["abs_rel"].get<double>(), f_contact = contact["F"]["abs_rel"].get<double>();
  std::printf("Bonn ground contact: F+B %.4f, F %.4f\n", fb_contact, f_contact);
  // 0.0918 / 0.1744, ground contact 0.0977 / 0.1842 since the venue segmenter decides at 0.3
  // with hysteresis (0.0957 / 0.1934 at 0.5; the targets are 0.10 / 0.20; 0.48 / 0.28
  // before the transient test, 0.101 / 0.208 with the shipped network).
  EXPECT_LE(fb, 0.10);
  EXPECT_LE(f, 0.20);
  EXPECT_LT(fb, fb_contact);
  EXPECT_LT(f, f_contact);
  fs::remove_all(dir);
}

TEST(RealRecordings, TumStaticRoomNoWorseWithLearnedMasks) {
  const fs::path data = test::SharedDataDir();
  if (data.empty() || !fs::is_directory(data / "tum_fr1_rpy_dev"))
    GTEST_SKIP() << "../shared/data/tum_fr1_rpy_dev is absent (a user's clone has no ../shared)";
  const fs::path dir = test::MakeTempDir("real_tum");
  RunDnd("import tum --in " + (data / "tum_fr1_rpy_dev").string() + " --out " + (dir / "ds").string() +
      " --query-every 5");
  RunDnd("map --threads 2 --input " + (dir / "ds" / "mapping").string() + " --out " + (dir / "map").string());
  const fs::path gt = dir / "ds" / "query_gt";
  RunDnd("query --threads 2 --map " + (dir / "map").string() + " --input " + (dir / "ds" / "query").string() +
      " --out " + (dir / "learned").string());
  RunDnd("query --threads 2 --masks none --map " + (dir / "map").string() + " --input " +
      (dir / "ds" / "query").string() + " --out " + (dir / "none").string());
  const double learned = EvalDepth(gt, dir / "learned")["F+B"]["abs_rel"].get<double>();
  const double none = EvalDepth(gt, dir / "none")["F+B"]["abs_rel"].get<double>();
  std::printf("TUM dev F+B: learned masks %.4f, none %.4f\n", learned, none);
  EXPECT_LE(learned, 0.06);          // 0.0527 (0.0512 at the old 0.5 decision, 0.118 with the shipped segmenter)
  EXPECT_LE(learned, none + 0.005);  // 0.0485 without masks: 0.0008 of margin
  fs::remove_all(dir);
}

}  // namespace
}  // namespace dnd
