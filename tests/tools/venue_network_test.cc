// The completion network learns the venue at map time: a recording with depth
// supervises the shipped model (MAP/completion_net.pt), the map's mover masks stand
// in for the masks the recording lacks, and dnd query uses that model for the map.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <numeric>
#include <sstream>

#include "core/fs.h"
#include "depth/completion.h"
#include "depth/network/train_data.h"
#include "depth/people/person_segmenter.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

constexpr int kSteps = 40;

// A mapping run with 10 people and no masks (as a real recording), short trainings.
const test::DndWorld& VenueWorld() {
  static const test::DndWorld world = test::CachedDndWorld(
      "venue_network_tiny3", "--preset tiny --seed 3 --mapping-people 10 --no-mapping-masks --threads 2",
      "--venue-segmenter-steps 20 --venue-network-steps " + std::to_string(kSteps) + " --threads 2");
  return world;
}

// Column `column` (0-based) of a loss log CSV, header skipped.
std::vector<double> LossColumn(const fs::path& csv_path, int column) {
  std::vector<double> values;
  std::istringstream csv(ReadTextFile(csv_path));
  std::string line;
  std::getline(csv, line);
  while (std::getline(csv, line)) {
    std::istringstream fields(line);
    std::string field;
    for (int i = 0; i <= column && std::getline(fields, field, ','); ++i) {
    }
    values.push_back(std::stod(field));
  }
  return values;
}

TEST(VenueNetwork, MapFineTunesTheShippedModelOnTheRecordingsDepth) {
  const test::DndWorld& world = VenueWorld();
  DND_REQUIRE_WORLD(world);
  const fs::path model = world.map / kVenueModelFile;
  ASSERT_TRUE(fs::is_regular_file(model));
  EXPECT_EQ(VenueModelPath(world.map), model.string());
  const nlohmann::json json = nlohmann::json::parse(ReadTextFile(world.map / "completion_net.json"));
  ASSERT_TRUE(json.contains("training")) << json.dump();
  EXPECT_EQ(json["training"]["steps"].get<int>(), kSteps);
  EXPECT_TRUE(json["training"]["supervised"].get<bool>());
  EXPECT_EQ(fs::path(json["training"]["init"].get<std::string>()).filename(), "dnd_small.pt");
  EXPECT_EQ(json["size"], "small");  // the shipped model's architecture
  // No checkpoint is left in the bundle; the loss log is, and its supervised L1 fell.
  EXPECT_FALSE(fs::exists(world.map / "completion_net.ckpt.pt"));
  const std::vector<double> l1 = LossColumn(world.map / "completion_net.loss.csv", 8);
  ASSERT_EQ(l1.size(), size_t(kSteps));
  const double first = std::accumulate(l1.begin(), l1.begin() + 10, 0.0) / 10;
  const double last = std::accumulate(l1.end() - 10, l1.end(), 0.0) / 10;
  std::printf("venue network L1: first 10 steps %.3f m, last 10 %.3f m\n", first, last);
  EXPECT_LT(last, first);
  const nlohmann::json manifest = nlohmann::json::parse(ReadTextFile(world.map / "manifest.json"));
  EXPECT_GT(manifest["build"]["timings_s"]["venue_network"].get<double>(), 0.0);

  // dnd query takes it for this map, and says so.
  const fs::path out = test::MakeTempDir("venue_network_query") / "pred";
  std::string log;
  const int code = test::RunCommand(test::DndBinary().string() + " query --threads 2 --map " + world.map.string() +
                                        " --input " + (world.dataset / "query").string() + " --out " + out.string(),
                                    &log);
  ASSERT_EQ(code, 0) << test::Tail(log);
  EXPECT_NE(log.find("network " + model.string()), std::string::npos) << test::Tail(log);
}

TEST(VenueNetwork, TrainingTakesTheMapsMoverMasksWhenTheRecordingHasNone) {
  const test::DndWorld& world = VenueWorld();
  DND_REQUIRE_WORLD(world);
  ASSERT_FALSE(fs::exists(world.dataset / "mapping" / "masks"));
  TrainDataOptions options;
  options.inputs = {world.dataset / "mapping"};
  options.maps = {world.map};
  options.flow = false;
  options.cache = false;
  const TrainDataset dataset(options);
  int64_t person_pixels = 0;
  for (size_t i = 0; i < dataset.size(); i += 4)
    person_pixels += cv::countNonZero(dataset.Sample(i).target->ids);
  // Ten people walked through the run: the transient test's masks label some of them.
  EXPECT_GT(person_pixels, 1000);

  // Without the map's masks there are none.
  const fs::path bare = test::MakeTempDir("venue_network_bare") / "map";
  fs::copy(world.map, bare, fs::copy_options::recursive);
  fs::remove_all(bare / "masks");
  options.maps = {bare};
  const TrainDataset unmasked(options);
  int64_t bare_pixels = 0;
  for (size_t i = 0; i < unmasked.size(); i += 4) bare_pixels += cv::countNonZero(unmasked.Sample(i).target->ids);
  EXPECT_EQ(bare_pixels, 0);
}

// The same no-mask world, for the segmenter: dnd map scored the shipped one on
// every mapping frame against the mover masks and trained a venue model exactly
// when their IoU is under 0.5 (--keep-shipped-segmenter-iou's default).
TEST(VenueNetwork, TheVenueSegmenterIsTrainedOnlyWhereTheShippedOneDisagrees) {
  const test::DndWorld& world = VenueWorld();
  DND_REQUIRE_WORLD(world);
  const nlohmann::json manifest = nlohmann::json::parse(ReadTextFile(world.map / "manifest.json"));
  ASSERT_TRUE(manifest["build"].contains("venue_segmenter")) << manifest["build"].dump();
  const nlohmann::json& decision = manifest["build"]["venue_segmenter"];
  EXPECT_EQ(decision["frames_scored"].get<int>(), 40);
  const double iou = decision["shipped_iou"].get<double>();
  std::printf("shipped segmenter against the mover masks: IoU %.3f\n", iou);
  EXPECT_GT(iou, 0.0);
  EXPECT_LT(iou, 1.0);
  const bool trained = decision["trained"].get<bool>();
  EXPECT_EQ(trained, iou < 0.5);
  EXPECT_EQ(fs::is_regular_file(world.map / "person_segmenter.pt"), trained);
  EXPECT_EQ(VenueSegmenterPath(world.map).empty(), !trained);
}

// A recording without depth (--source sfm --mvs): the MVS depth maps supervise it.
TEST(VenueNetwork, ImageOnlyMapLearnsFromItsMvsDepth) {
  static const test::DndWorld world = test::CachedDndWorld(
      "venue_network_tiny3_mvs", "--preset tiny --seed 3 --no-mapping-masks --mapping-frames 20 --threads 2",
      "--source sfm --mvs --venue-network-steps " + std::to_string(kSteps) + " --threads 2");
  DND_REQUIRE_WORLD(world);
  const fs::path model = world.map / kVenueModelFile;
  ASSERT_TRUE(fs::is_regular_file(model));
  const nlohmann::json json = nlohmann::json::parse(ReadTextFile(world.map / "completion_net.json"));
  EXPECT_TRUE(json["training"]["supervised"].get<bool>());
  const nlohmann::json manifest = nlohmann::json::parse(ReadTextFile(world.map / "manifest.json"));
  EXPECT_EQ(manifest["source"], "sfm");
  EXPECT_NE(manifest.dump().find("supervised by the MVS depth"), std::string::npos);
  // Metric targets in the cameras' own frames: the shipped model, which knows this
  // venue, is decimetres from them (mean 0.31 m over the 40 steps, 0.16 m before the
  // consistency bounds were widened for real poses and let noisier MVS pixels into the
  // targets; the steps' batches differ by +-0.1 m, too much for a falling loss to show
  // in 40); depth carried to the wrong pixels or at another scale would be metres off.
  const std::vector<double> l1 = LossColumn(world.map / "completion_net.loss.csv", 8);
  ASSERT_EQ(l1.size(), size_t(kSteps));
  const double mean = std::accumulate(l1.begin(), l1.end(), 0.0) / kSteps;
  std::printf("venue network on MVS depth: mean supervised L1 %.3f m\n", mean);
  EXPECT_GT(mean, 0.0);
  EXPECT_LT(mean, 0.45);

  // dnd query takes it for this map.
  const fs::path out = test::MakeTempDir("venue_network_mvs_query") / "pred";
  std::string log;
  const int code = test::RunCommand(test::DndBinary().string() + " query --threads 2 --method network --map " +
                                        world.map.string() + " --input " + (world.dataset / "query").string() +
                                        " --out " + out.string(),
                                    &log);
  ASSERT_EQ(code, 0) << test::Tail(log);
  EXPECT_NE(log.find("network " + model.string()), std::string::npos) << test::Tail(log);
}

TEST(VenueNetwork, NoVenueNetworkLeavesTheShippedModel) {
  const test::DndWorld& world = VenueWorld();
  DND_REQUIRE_WORLD(world);
  const fs::path dir = test::MakeTempDir("venue_network_off");
  std::string log;
  const int code = test::RunCommand(test::DndBinary().string() + " map --threads 2 --no-venue-network --no-venue-segmenter --input " +
                                        (world.dataset / "mapping").string() + " --out " + (dir / "map").string(),
                                    &log);
  ASSERT_EQ(code, 0) << test::Tail(log);
  EXPECT_FALSE(fs::exists(dir / "map" / kVenueModelFile));
  EXPECT_EQ(VenueModelPath(dir / "map"), "");
}

}  // namespace
}  // namespace dnd
