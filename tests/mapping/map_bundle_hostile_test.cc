// Hostile map bundles (issue 23): stores that pass their checksum but hold inf/NaN,
// manifests nested a million deep or declaring absurd cameras. Load must refuse
// each with an InputError naming the file, not crash later or throw bad_alloc.
#include <gtest/gtest.h>

#include <fstream>
#include <limits>
#include <string>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "mapping/map_bundle.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

MapBundle SmallBundle() {
  MapBundle map;
  map.cameras["cam0"] = Camera::Pinhole(32, 24, 30, 30, 15.5, 11.5);
  for (int i = 0; i < 3; ++i) {
    MapPoint p;
    p.point_in_world = Eigen::Vector3f(0.1f * i, 0, 2);
    p.track_length = 2;
    map.points.push_back(p);
  }
  MapImage im;
  im.name = "a.png";
  im.camera_id = "cam0";
  im.descriptors.create(0, 128, CV_8U);
  map.images.push_back(im);
  map.dense.push_back({Eigen::Vector3f(1, 2, 3), Eigen::Vector3f(0, 0, 1), Eigen::Matrix<uint8_t, 3, 1>(1, 2, 3), {0}});
  return map;
}

void ExpectLoadFails(const fs::path& dir, const std::string& file, const std::string& what) {
  try {
    MapBundle::Load(dir);
    ADD_FAILURE() << "Load accepted the bundle; expected an InputError naming " << file;
  } catch (const InputError& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find(file), std::string::npos) << message;
    EXPECT_NE(message.find(what), std::string::npos) << message;
  }
}

TEST(MapBundleHostile, NonFiniteStoredValuesAreRefusedOnLoad) {
  const float inf = std::numeric_limits<float>::infinity();
  const auto dir = test::MakeTempDir("bundle_nan");
  SmallBundle().Save(dir / "map");
  ASSERT_NO_THROW(MapBundle::Load(dir / "map"));

  MapBundle bad = SmallBundle();
  bad.points[1].point_in_world.z() = std::numeric_limits<float>::quiet_NaN();
  bad.Save(dir / "map");
  ExpectLoadFails(dir / "map", "points.bin", "point 1 has a non-finite");

  bad = SmallBundle();
  bad.dense[0].point_in_world.x() = inf;
  bad.Save(dir / "map");
  ExpectLoadFails(dir / "map", "dense.bin", "dense point 0");

  bad = SmallBundle();
  bad.images[0].cam_from_world.translation.y() = std::numeric_limits<double>::infinity();
  bad.Save(dir / "map");
  ExpectLoadFails(dir / "map", "images.bin", "a.png");
}

TEST(MapBundleHostile, DeeplyNestedManifestIsRefusedNotOverflowingTheStack) {
  const auto dir = test::MakeTempDir("bundle_deep");
  SmallBundle().Save(dir / "map");
  const fs::path manifest = dir / "map" / "manifest.json";
  std::string text = ReadTextFile(manifest);
  const size_t brace = text.rfind('}');
  ASSERT_NE(brace, std::string::npos);
  const int depth = 1000000;
  text = text.substr(0, brace) + ", \"extra\": " + std::string(depth, '[') + std::string(depth, ']') + "}\n";
  std::ofstream(manifest) << text;
  ExpectLoadFails(dir / "map", "manifest.json", "nested deeper");

  // Nesting that a caller's options may well have still loads.
  text = ReadTextFile(manifest);
  text = text.substr(0, text.find(", \"extra\"")) + ", \"extra\": " + std::string(20, '[') +
         std::string(20, ']') + "}\n";
  std::ofstream(manifest) << text;
  EXPECT_NO_THROW(MapBundle::Load(dir / "map"));
}

TEST(MapBundleHostile, AbsurdManifestCamerasNameTheManifest) {
  const auto dir = test::MakeTempDir("bundle_camera");
  SmallBundle().Save(dir / "map");
  const fs::path manifest = dir / "map" / "manifest.json";
  const nlohmann::json good = nlohmann::json::parse(ReadTextFile(manifest));
  for (const auto& [width, height] : {std::pair{2147483647, 2147483647}, std::pair{0, 24}, std::pair{32, -5}}) {
    SCOPED_TRACE(std::to_string(width) + "x" + std::to_string(height));
    nlohmann::json bad = good;
    bad["cameras"]["cam0"]["width"] = width;
    bad["cameras"]["cam0"]["height"] = height;
    std::ofstream(manifest) << bad.dump();
    ExpectLoadFails(dir / "map", "manifest.json", "camera cam0");
  }
}

}  // namespace
}  // namespace dnd
