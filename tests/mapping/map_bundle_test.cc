#include "mapping/map_bundle.h"

#include <fstream>

#include <gtest/gtest.h>

#include "core/error.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

MapBundle SampleBundle() {
  MapBundle map;
  map.cameras["cam0"] = Camera::FromModel("OPENCV", 64, 48, {50, 51, 31.5, 23.5, -0.1, 0.01, 0.001, 0.002});
  map.cameras["cam1"] = Camera::Pinhole(32, 24, 30, 30, 15.5, 11.5);
  for (int i = 0; i < 5; ++i) {
    MapPoint p;
    p.point_in_world = Eigen::Vector3f(0.1f * i, -0.2f * i, 1.5f + i);
    p.color << static_cast<uint8_t>(10 * i), 200, static_cast<uint8_t>(255 - i);
    p.error = 0.25f * i;
    p.track_length = 2 + i;
    map.points.push_back(p);
  }
  for (int k = 0; k < 2; ++k) {
    MapImage im;
    im.name = "cam" + std::to_string(k) + "/frame_" + std::to_string(k) + ".png";
    im.camera_id = "cam" + std::to_string(k);
    im.cam_from_world = Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.3 * (k + 1), Eigen::Vector3d(1, 2, 3).normalized())),
                                Eigen::Vector3d(0.5 * k, -1, 2));
    const int n = 3 + k;
    im.descriptors.create(n, 128, CV_8U);
    for (int i = 0; i < n; ++i) {
      im.keypoints.emplace_back(cv::Point2f(1.5f * i, 2.25f + i), 3.5f + i, 45.f * i, 0.01f * i, i);
      for (int j = 0; j < 128; ++j) im.descriptors.at<uint8_t>(i, j) = static_cast<uint8_t>((i * 31 + j * 7 + k) % 256);
      im.point_ids.push_back(i % 2 ? -1 : i);
    }
    map.images.push_back(im);
  }
  map.dense.push_back({Eigen::Vector3f(1, 2, 3), Eigen::Vector3f(0, 0, 1), Eigen::Matrix<uint8_t, 3, 1>(1, 2, 3), {0, 1}});
  map.dense.push_back({Eigen::Vector3f(4, 5, 6), Eigen::Vector3f(1, 0, 0), Eigen::Matrix<uint8_t, 3, 1>(4, 5, 6), {}});
  map.dense.push_back({Eigen::Vector3f(-1, 0, 2), Eigen::Vector3f(0, 1, 0), Eigen::Matrix<uint8_t, 3, 1>(7, 8, 9), {1}});
  map.retrieval_blob = {1, 2, 3, 4, 250};
  map.info = {{"source", "depth"}, {"timings_s", {{"features", 1.5}}}};
  map.floor_in_world = Plane3d::FromCoefficients({0.0, 0.0, 1.0, 0.0});
  map.ceiling_in_world = Plane3d::FromCoefficients({0.0, 0.0, -1.0, 3.5});
  return map;
}

void ExpectEqual(const MapBundle& a, const MapBundle& b) {
  ASSERT_EQ(a.cameras.size(), b.cameras.size());
  for (const auto& [id, cam] : a.cameras) {
    ASSERT_TRUE(b.cameras.count(id));
    EXPECT_EQ(cam.model, b.cameras.at(id).model);
    EXPECT_EQ(cam.width, b.cameras.at(id).width);
    EXPECT_EQ(cam.height, b.cameras.at(id).height);
    EXPECT_EQ(cam.params, b.cameras.at(id).params);
  }
  ASSERT_EQ(a.points.size(), b.points.size());
  for (size_t i = 0; i < a.points.size(); ++i) {
    EXPECT_EQ(a.points[i].point_in_world, b.points[i].point_in_world);
    EXPECT_EQ(a.points[i].color, b.points[i].color);
    EXPECT_EQ(a.points[i].error, b.points[i].error);
    EXPECT_EQ(a.points[i].track_length, b.points[i].track_length);
  }
  ASSERT_EQ(a.images.size(), b.images.size());
  for (size_t i = 0; i < a.images.size(); ++i) {
    const MapImage &x = a.images[i], &y = b.images[i];
    EXPECT_EQ(x.name, y.name);
    EXPECT_EQ(x.camera_id, y.camera_id);
    EXPECT_EQ(x.cam_from_world.rotation.coeffs(), y.cam_from_world.rotation.coeffs());
    EXPECT_EQ(x.cam_from_world.translation, y.cam_from_world.translation);
    ASSERT_EQ(x.keypoints.size(), y.keypoints.size());
    for (size_t k = 0; k < x.keypoints.size(); ++k) {
      EXPECT_EQ(x.keypoints[k].pt, y.keypoints[k].pt);
      EXPECT_EQ(x.keypoints[k].size, y.keypoints[k].size);
      EXPECT_EQ(x.keypoints[k].angle, y.keypoints[k].angle);
      EXPECT_EQ(x.keypoints[k].response, y.keypoints[k].response);
      EXPECT_EQ(x.keypoints[k].octave, y.keypoints[k].octave);
    }
    EXPECT_EQ(cv::norm(x.descriptors, y.descriptors, cv::NORM_INF), 0.0);
    EXPECT_EQ(x.point_ids, y.point_ids);
  }
  ASSERT_EQ(a.dense.size(), b.dense.size());
  for (size_t i = 0; i < a.dense.size(); ++i) {
    EXPECT_EQ(a.dense[i].point_in_world, b.dense[i].point_in_world);
    EXPECT_EQ(a.dense[i].normal, b.dense[i].normal);
    EXPECT_EQ(a.dense[i].color, b.dense[i].color);
    EXPECT_EQ(a.dense[i].views, b.dense[i].views);
  }
  EXPECT_EQ(a.retrieval_blob, b.retrieval_blob);
  EXPECT_EQ(a.info, b.info);
  for (const auto& [pa, pb] : {std::pair{&a.floor_in_world, &b.floor_in_world},
                               std::pair{&a.ceiling_in_world, &b.ceiling_in_world}}) {
    ASSERT_EQ(pa->has_value(), pb->has_value());
    if (!*pa) continue;
    EXPECT_EQ((*pa)->normal(), (*pb)->normal());
    EXPECT_EQ((*pa)->offset(), (*pb)->offset());
  }
}

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}
void Spit(const fs::path& p, const std::string& s) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out << s;
}

TEST(MapBundle, SaveLoadRoundTripIsExact) {
  const fs::path dir = test::MakeTempDir("map_bundle") / "map";
  const MapBundle map = SampleBundle();
  map.Save(dir);
  for (const char* f : {"manifest.json", "points.ply", "points.bin", "images.bin", "dense.bin", "retrieval.bin"})
    EXPECT_TRUE(fs::exists(dir / f)) << f;
  const nlohmann::json manifest = nlohmann::json::parse(Slurp(dir / "manifest.json"));
  EXPECT_EQ(manifest["points"], 5);
  EXPECT_EQ(manifest["version"], kMapBundleVersion);
  // The planes keep the manifest's format, [nx, ny, nz, d], and stay out of info.
  EXPECT_EQ(manifest["floor_plane"], nlohmann::json::parse("[0.0, 0.0, 1.0, 0.0]"));
  EXPECT_EQ(manifest["ceiling_plane"], nlohmann::json::parse("[0.0, 0.0, -1.0, 3.5]"));
  const MapBundle loaded = MapBundle::Load(dir);
  EXPECT_FALSE(loaded.info.contains("floor_plane"));
  EXPECT_FALSE(loaded.info.contains("ceiling_plane"));
  ExpectEqual(map, loaded);
  // The PLY header announces exactly the points written after it (15 bytes each).
  const std::string ply = Slurp(dir / "points.ply");
  const size_t end = ply.find("end_header\n");
  ASSERT_NE(end, std::string::npos);
  EXPECT_NE(ply.find("element vertex 5\n"), std::string::npos);
  EXPECT_EQ(ply.size() - (end + 11), 5u * 15u);
}

// The extractor a bundle records (for reports; queries do not follow it): bundles
// from before the option (features recorded without first_octave) were made with
// the doubled octave.
TEST(MapBundle, RecordedOctaves) {
  MapBundle map;
  FeatureOptions f;
  f.first_octave = 0;
  f.double_below_long_side = 123;
  EXPECT_FALSE(RecordedOctaves(map, &f));
  map.info["options"] = {{"mvs", false}};
  EXPECT_FALSE(RecordedOctaves(map, &f));
  EXPECT_EQ(f.first_octave, 0);
  EXPECT_EQ(f.double_below_long_side, 123);
  map.info["options"]["features"] = {{"max_features", 2000}};  // a bundle from before the option
  EXPECT_TRUE(RecordedOctaves(map, &f));
  EXPECT_EQ(f.first_octave, -1);
  EXPECT_EQ(f.FirstOctaveFor(cv::Size(640, 480)), -1);
  map.info["options"]["features"]["first_octave"] = 0;
  map.info["options"]["features"]["double_below_long_side"] = 640;
  const fs::path dir = test::MakeTempDir("map_bundle_octave") / "map";
  map.cameras["cam"] = Camera::FromModel("PINHOLE", 64, 48, {50, 50, 32, 24});
  map.Save(dir);
  FeatureOptions g;
  g.first_octave = -1;
  EXPECT_TRUE(RecordedOctaves(MapBundle::Load(dir), &g));
  EXPECT_EQ(g.first_octave, 0);
  EXPECT_EQ(g.FirstOctaveFor(cv::Size(640, 480)), 0);
  EXPECT_EQ(g.FirstOctaveFor(cv::Size(320, 240)), -1);
  map.info["options"]["features"]["first_octave"] = 2;
  EXPECT_THROW(RecordedOctaves(map, &g), InputError);
  map.info["options"]["features"]["first_octave"] = "0";
  EXPECT_THROW(RecordedOctaves(map, &g), InputError);
}

// The detection settings a map and its queries share (adaptive detection) travel
// in the manifest and come back for the localiser; the query keeps its own octave
// and cap. A bundle from before adaptive detection gets none.
TEST(MapBundle, RecordedFeatureOptions) {
  MapBundle map;
  FeatureOptions query;
  EXPECT_FALSE(RecordedFeatureOptions(map, &query));
  FeatureOptions built;
  built.first_octave = -1;
  built.target_features = 777;
  built.min_contrast_threshold = 0.0025;
  built.contrast_threshold = 0.03;
  built.full_contrast_spread = 0.3;
  built.soft_target_features = 1200;
  map.info["options"] = {{"features", FeatureOptionsToJson(built)}};
  const fs::path dir = test::MakeTempDir("map_bundle_features") / "map";
  map.cameras["cam"] = Camera::FromModel("PINHOLE", 64, 48, {50, 50, 32, 24});
  map.Save(dir);
  query.first_octave = 0;
  query.max_features = 1500;
  query.target_features = 5;
  ASSERT_TRUE(RecordedFeatureOptions(MapBundle::Load(dir), &query));
  EXPECT_EQ(query.target_features, 777);
  EXPECT_DOUBLE_EQ(query.min_contrast_threshold, 0.0025);
  EXPECT_DOUBLE_EQ(query.contrast_threshold, 0.03);
  EXPECT_DOUBLE_EQ(query.full_contrast_spread, 0.3);
  EXPECT_EQ(query.soft_target_features, 1200);
  EXPECT_EQ(query.first_octave, 0);
  EXPECT_EQ(query.max_features, 1500);
  map.info["options"]["features"].erase("target_features");  // a bundle from before
  ASSERT_TRUE(RecordedFeatureOptions(map, &query));
  EXPECT_EQ(query.target_features, 0);
  // Before full_contrast_spread the thresholds were absolute, whatever the query's default.
  map.info["options"]["features"].erase("full_contrast_spread");
  map.info["options"]["features"].erase("soft_target_features");
  query.full_contrast_spread = 0.4;
  query.soft_target_features = 1000;
  ASSERT_TRUE(RecordedFeatureOptions(map, &query));
  EXPECT_EQ(query.full_contrast_spread, 0.0);
  EXPECT_EQ(query.soft_target_features, 0);
  map.info["options"]["features"]["full_contrast_spread"] = 1.5;
  EXPECT_THROW(RecordedFeatureOptions(map, &query), InputError);
  map.info["options"]["features"]["full_contrast_spread"] = 0.4;
  map.info["options"]["features"]["target_features"] = "500";
  EXPECT_THROW(RecordedFeatureOptions(map, &query), InputError);
  map.info["options"]["features"]["target_features"] = -3;
  EXPECT_THROW(RecordedFeatureOptions(map, &query), InputError);
  // An integer too large for an int is refused by name, not cast (undefined behaviour).
  map.info["options"]["features"]["target_features"] = 500;
  map.info["options"]["features"]["octave_layers"] = int64_t{1000000000000000000};
  try {
    RecordedFeatureOptions(map, &query);
    ADD_FAILURE() << "octave_layers 1e18 was accepted";
  } catch (const InputError& e) {
    // Its own reason: a plain build without the range check also ended in an error (the
    // cast happened to give a negative count), for the wrong reason.
    EXPECT_NE(std::string(e.what()).find("octave_layers 1000000000000000000 is outside"), std::string::npos)
        << e.what();
  }
}

TEST(MapBundle, SaveReplacesAnExistingBundleAndLeavesNoStaging) {
  const fs::path parent = test::MakeTempDir("map_bundle");
  const fs::path dir = parent / "map";
  MapBundle map = SampleBundle();
  map.Save(dir);
  map.points.pop_back();
  for (MapImage& im : map.images)
    for (int32_t& id : im.point_ids)
      if (id == 4) id = -1;
  map.Save(dir);
  EXPECT_EQ(MapBundle::Load(dir).points.size(), 4u);
  int entries = 0;
  for (const auto& e : fs::directory_iterator(parent)) {
    (void)e;
    ++entries;
  }
  EXPECT_EQ(entries, 1);  // only "map": no staging or ".old" folder left
}

TEST(MapBundle, EmptyOptionalStoresRoundTrip) {
  const fs::path dir = test::MakeTempDir("map_bundle") / "map";
  MapBundle map = SampleBundle();
  map.dense.clear();
  map.retrieval_blob.clear();
  map.Save(dir);
  EXPECT_FALSE(fs::exists(dir / "dense.bin"));
  EXPECT_FALSE(fs::exists(dir / "retrieval.bin"));
  ExpectEqual(map, MapBundle::Load(dir));
}

TEST(MapBundle, RefusesAnotherFormatVersion) {
  const fs::path dir = test::MakeTempDir("map_bundle") / "map";
  SampleBundle().Save(dir);
  nlohmann::json manifest = nlohmann::json::parse(Slurp(dir / "manifest.json"));
  manifest["version"] = kMapBundleVersion + 1;
  Spit(dir / "manifest.json", manifest.dump());
  try {
    MapBundle::Load(dir);
    FAIL() << "a bundle of another version loaded";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("version"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("manifest.json"), std::string::npos) << e.what();
  }
}

// Version 1 bundles stored dense points without their observing images; reading
// one as version 2 would misparse dense.bin: it is refused, with the way out.
TEST(MapBundle, RefusesVersion1WithoutDenseObservers) {
  const fs::path dir = test::MakeTempDir("map_bundle") / "map";
  SampleBundle().Save(dir);
  nlohmann::json manifest = nlohmann::json::parse(Slurp(dir / "manifest.json"));
  manifest["version"] = 1;
  Spit(dir / "manifest.json", manifest.dump());
  try {
    MapBundle::Load(dir);
    FAIL() << "a version 1 bundle loaded";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("version 1 is not supported"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("rebuild the map"), std::string::npos) << e.what();
  }
}

TEST(MapBundle, DenseObserversOutsideTheImagesAreRefused) {
  const fs::path dir = test::MakeTempDir("map_bundle") / "map";
  MapBundle map = SampleBundle();
  map.dense[0].views = {0, 2};  // the bundle has 2 images
  EXPECT_THROW(map.Save(dir), InternalError);
}

// Each damage must be an InputError naming the damaged file.
void ExpectDamaged(const fs::path& dir, const std::string& file) {
  try {
    MapBundle::Load(dir);
    FAIL() << "damaged bundle loaded (" << file << ")";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(file), std::string::npos) << e.what();
  }
}

TEST(MapBundle, DamagedBundlesAreInputErrors) {
  const fs::path base = test::MakeTempDir("map_bundle");
  auto fresh = [&](const std::string& name) {
    const fs::path dir = base / name;
    SampleBundle().Save(dir);
    return dir;
  };
  {  // truncated point store
    const fs::path dir = fresh("truncated");
    const std::string s = Slurp(dir / "points.bin");
    Spit(dir / "points.bin", s.substr(0, s.size() - 9));
    ExpectDamaged(dir, "points.bin");
  }
  {  // one flipped bit in the image store
    const fs::path dir = fresh("flipped");
    std::string s = Slurp(dir / "images.bin");
    s[s.size() / 2] ^= 0x10;
    Spit(dir / "images.bin", s);
    ExpectDamaged(dir, "images.bin");
  }
  {  // missing store
    const fs::path dir = fresh("missing");
    fs::remove(dir / "images.bin");
    ExpectDamaged(dir, "images.bin");
  }
  {  // manifest that is not JSON
    const fs::path dir = fresh("garbage");
    Spit(dir / "manifest.json", "{\"format\": \"dnd-map\", \"vers");
    ExpectDamaged(dir, "manifest.json");
  }
  {  // manifest count disagrees with the store
    const fs::path dir = fresh("count");
    nlohmann::json m = nlohmann::json::parse(Slurp(dir / "manifest.json"));
    m["points"] = 6;
    Spit(dir / "manifest.json", m.dump());
    ExpectDamaged(dir, "points.bin");
  }
  {  // a floor plane that is no plane
    const fs::path dir = fresh("floor");
    nlohmann::json m = nlohmann::json::parse(Slurp(dir / "manifest.json"));
    m["floor_plane"] = {0.0, 0.0, 0.0, 1.0};
    Spit(dir / "manifest.json", m.dump());
    ExpectDamaged(dir, "manifest.json");
    m["floor_plane"] = {0.0, 1.0};
    Spit(dir / "manifest.json", m.dump());
    ExpectDamaged(dir, "manifest.json");
  }
  {  // a map without planes has none
    const fs::path dir = fresh("no_planes");
    nlohmann::json m = nlohmann::json::parse(Slurp(dir / "manifest.json"));
    m.erase("floor_plane");
    m.erase("ceiling_plane");
    Spit(dir / "manifest.json", m.dump());
    const MapBundle loaded = MapBundle::Load(dir);
    EXPECT_FALSE(loaded.floor_in_world);
    EXPECT_FALSE(loaded.ceiling_in_world);
  }
  {  // retrieval announced but absent
    const fs::path dir = fresh("retrieval");
    fs::remove(dir / "retrieval.bin");
    ExpectDamaged(dir, "retrieval.bin");
  }
  {  // not a bundle at all
    const fs::path dir = base / "empty";
    fs::create_directories(dir);
    ExpectDamaged(dir, "manifest.json");
    ExpectDamaged(base / "does_not_exist", "does_not_exist");
  }
}

}  // namespace
}  // namespace dnd
