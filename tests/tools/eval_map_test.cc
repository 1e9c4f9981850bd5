// dnd eval map end to end: the tiny venue's depth-source map lies on the true
// surfaces of its scene.json (median distance in millimetres), bad input exits 2.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

int Dnd(const std::string& args, std::string* output) {
  return test::RunCommand(test::DndBinary().string() + " " + args + " 2>&1", output);
}

TEST(EvalMap, TinyVenueMapPointsLieOnTheTrueSurfaces) {
  // Same world as the query e2e test, so the cache is shared.
  const test::DndWorld world =
      test::CachedDndWorld("e2e_tiny7", "--preset tiny --seed 7 --threads 2", "--threads 2");
  DND_REQUIRE_WORLD(world);
  const auto dir = test::MakeTempDir("eval_map");
  const fs::path json_path = dir / "map_eval.json";
  std::string output;
  ASSERT_EQ(Dnd("eval map --map " + world.map.string() + " --scene " + (world.dataset / "scene.json").string() +
                    " --json " + json_path.string(),
                &output),
            0)
      << test::Tail(output);
  EXPECT_NE(output.find("| sparse |"), std::string::npos) << output;
  const nlohmann::json result = nlohmann::json::parse(ReadTextFile(json_path));
  const nlohmann::json manifest = nlohmann::json::parse(ReadTextFile(world.map / "manifest.json"));
  EXPECT_EQ(result["sparse"]["points"].get<int>(), manifest["points"].get<int>());
  // Lifted from exact synthetic depth: measured median 2 mm, p90 7 mm; points on the
  // people who walked through the mapping run (~2.5 %) are the far tail.
  EXPECT_LT(result["sparse"]["median_m"].get<double>(), 0.01);
  EXPECT_LT(result["sparse"]["p90_m"].get<double>(), 0.03);
  EXPECT_GT(result["sparse"]["within_5cm"].get<double>(), 0.9);
  EXPECT_FALSE(result.contains("dense"));
  // ETH3D's table, of the sparse cloud here (no dense one): the same points, so the
  // same mean distance; completeness of the surfaces the 40 map images see.
  EXPECT_NE(output.find("| all |"), std::string::npos) << output;
  const nlohmann::json& ac = result["accuracy_completeness"];
  EXPECT_EQ(ac["cloud"].get<std::string>(), "sparse");
  EXPECT_EQ(ac["all"]["points"].get<int>(), manifest["points"].get<int>());
  EXPECT_NEAR(ac["all"]["accuracy_mean_m"].get<double>(), result["sparse"]["mean_m"].get<double>(), 1e-6);
  EXPECT_GT(ac["all"]["samples"].get<int>(), 100000);
  const double c2 = ac["all"]["completeness"]["2cm"].get<double>(), c10 = ac["all"]["completeness"]["10cm"].get<double>();
  EXPECT_GT(c2, 0.0);
  EXPECT_LT(c2, c10);
  EXPECT_LT(c10, 1.0);
  EXPECT_GT(ac["surfaces"].size(), 10u);
  fs::remove_all(dir);
}

TEST(EvalMap, BadInputExitsTwoWithOneLine) {
  const auto dir = test::MakeTempDir("eval_map_bad");
  std::string output;
  // Not a map bundle.
  WriteTextFile(dir / "scene.json", R"({"planes": [], "boxes": []})");
  EXPECT_EQ(Dnd("eval map --map " + dir.string() + " --scene " + (dir / "scene.json").string(), &output), 2)
      << output;
  // No scene file.
  EXPECT_EQ(Dnd("eval map --map " + dir.string() + " --scene " + (dir / "missing.json").string(), &output), 2)
      << output;
  EXPECT_NE(output.find("missing.json"), std::string::npos) << output;
  // A JSON that is not a scene.
  WriteTextFile(dir / "other.json", R"({"format": "something else"})");
  EXPECT_EQ(Dnd("eval map --map " + dir.string() + " --scene " + (dir / "other.json").string(), &output), 2)
      << output;
  EXPECT_NE(output.find("planes"), std::string::npos) << output;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace dnd
