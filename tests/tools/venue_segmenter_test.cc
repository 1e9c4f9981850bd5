// A mapping recording without person masks, as real venues come: dnd map finds its
// movers, stores them as the bundle's masks, fine-tunes the person segmenter on
// them (MAP/person_segmenter.pt), and dnd query uses that segmenter for the map.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <numeric>
#include <sstream>

#include "core/fs.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

const test::DndWorld& NoMasksWorld() {
  static const test::DndWorld world = test::CachedDndWorld(
      "venue_segmenter_tiny3_always", "--preset tiny --seed 3 --mapping-people 10 --no-mapping-masks --threads 2",
      "--dense --venue-segmenter-steps 100 --keep-shipped-segmenter-iou 2 --no-venue-network --threads 2");
  return world;
}

TEST(VenueSegmenter, MapWithoutMasksLearnsItsPeople) {
  const test::DndWorld& world = NoMasksWorld();
  DND_REQUIRE_WORLD(world);
  EXPECT_FALSE(fs::exists(world.dataset / "mapping" / "masks")) << "--no-mapping-masks wrote masks";
  // The movers are in the bundle, in the kapture mask layout.
  ASSERT_TRUE(fs::is_directory(world.map / "masks"));
  int masks = 0;
  for (const auto& entry : fs::recursive_directory_iterator(world.map / "masks")) masks += entry.is_regular_file();
  EXPECT_GT(masks, 10);
  const nlohmann::json manifest = nlohmann::json::parse(ReadTextFile(world.map / "manifest.json"));
  EXPECT_GT(manifest["build"]["transients"]["keypoints_unlifted"].get<int64_t>(), 0);
  // The venue's segmenter, trained from the shipped one (always, with the agreement
  // test turned off: > 1): its loss fell.
  ASSERT_TRUE(manifest["build"].contains("venue_segmenter")) << manifest["build"].dump();
  EXPECT_TRUE(manifest["build"]["venue_segmenter"]["trained"].get<bool>());
  EXPECT_EQ(manifest["build"]["venue_segmenter"]["frames_scored"].get<int>(), 0);
  ASSERT_TRUE(fs::is_regular_file(world.map / "person_segmenter.pt"));
  const nlohmann::json model = nlohmann::json::parse(ReadTextFile(world.map / "person_segmenter.json"));
  ASSERT_TRUE(model.contains("training")) << model.dump();
  EXPECT_EQ(model["training"]["steps"].get<int>(), 100);
  // Its loss fell: the last third of the steps against the first (the loss log's second column).
  std::vector<double> losses;
  std::istringstream csv(ReadTextFile(world.map / "person_segmenter.pt.loss.csv"));
  std::string line;
  std::getline(csv, line);  // header
  while (std::getline(csv, line)) losses.push_back(std::stod(line.substr(line.find(',') + 1)));
  ASSERT_EQ(losses.size(), 100u);
  const double first = std::accumulate(losses.begin(), losses.begin() + 30, 0.0) / 30;
  const double last = std::accumulate(losses.end() - 30, losses.end(), 0.0) / 30;
  std::printf("venue segmenter loss: first 30 steps %.3f, last 30 %.3f\n", first, last);
  EXPECT_LT(last, first);

  // dnd query picks it up for this map, and the log says so.
  const fs::path out = test::MakeTempDir("venue_segmenter_query") / "pred";
  std::string log;
  const int code = test::RunCommand(test::DndBinary().string() + " query --threads 2 --map " + world.map.string() +
                                        " --input " + (world.dataset / "query").string() + " --out " + out.string(),
                                    &log);
  ASSERT_EQ(code, 0) << test::Tail(log);
  EXPECT_NE(log.find("segmenter " + (world.map / "person_segmenter.pt").string()), std::string::npos)
      << test::Tail(log);
}

TEST(VenueSegmenter, TrainSegmenterRefusesAMapWithoutMovers) {
  const test::DndWorld& world = NoMasksWorld();
  DND_REQUIRE_WORLD(world);
  // A copy of the bundle without its masks/: nothing to learn from.
  const fs::path dir = test::MakeTempDir("venue_segmenter_nomasks");
  fs::copy(world.map, dir / "map", fs::copy_options::recursive);
  fs::remove_all(dir / "map" / "masks");
  std::string log;
  const int code = test::RunCommand(test::DndBinary().string() + " train-segmenter --input-map " +
                                        (dir / "map").string() + " --init " +
                                        (world.map / "person_segmenter.pt").string() + " --out " +
                                        (dir / "seg.pt").string() + " --steps 2",
                                    &log);
  EXPECT_NE(code, 0);
  EXPECT_NE(log.find("no mover masks"), std::string::npos) << test::Tail(log);
  EXPECT_FALSE(fs::exists(dir / "seg.pt"));
}

}  // namespace
}  // namespace dnd
