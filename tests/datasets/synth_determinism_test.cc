// Same options -> same bytes (whatever the thread count); options are checked;
// the optional outputs (LiDAR, distortion, blur, exposure) are written as documented.
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <fstream>
#include <map>
#include <sstream>

#include "core/depth_io.h"
#include "core/error.h"
#include "datasets/kapture.h"
#include "datasets/synth_venue.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

std::map<std::string, std::string> ReadTree(const fs::path& root) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(root)) {
    if (!e.is_regular_file()) continue;
    std::ifstream in(e.path(), std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    files[fs::relative(e.path(), root).generic_string()] = ss.str();
  }
  return files;
}

SynthOptions SmallRun(uint64_t seed) {
  SynthOptions o;
  o.preset = SynthPreset::kTiny;
  o.seed = seed;
  o.mapping_frames = 6;
  o.query_frames = 4;
  o.query_frames_per_run = 2;
  o.train_sequences = 1;
  o.train_frames = 4;
  o.lidar = true;
  o.distortion = true;
  o.exposure_jitter = 0.2;
  o.motion_blur_samples = 3;
  return o;
}

TEST(SynthDeterminism, SameSeedSameBytesAnyThreadCount) {
  const fs::path dir = test::MakeTempDir("synth_det");
  {
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    GenerateSyntheticVenue(SmallRun(3), dir / "a");
  }
  {
    tbb::global_control two(tbb::global_control::max_allowed_parallelism, 2);
    GenerateSyntheticVenue(SmallRun(3), dir / "b");
  }
  GenerateSyntheticVenue(SmallRun(4), dir / "c");
  const auto a = ReadTree(dir / "a"), b = ReadTree(dir / "b"), c = ReadTree(dir / "c");
  ASSERT_GT(a.size(), 40u);
  ASSERT_EQ(a.size(), b.size());
  for (const auto& [path, bytes] : a) {
    ASSERT_TRUE(b.count(path)) << path;
    EXPECT_TRUE(bytes == b.at(path)) << path << " differs between runs";
  }
  // Another seed gives another venue.
  ASSERT_TRUE(c.count("query/sensors/records_data/q00/000000.png"));
  EXPECT_NE(a.at("query/sensors/records_data/q00/000000.png"), c.at("query/sensors/records_data/q00/000000.png"));
  EXPECT_NE(a.at("scene.json"), c.at("scene.json"));

  // Optional outputs: OPENCV intrinsics, 16-line LiDAR depth in mapping/.
  const Kapture mapping = ReadKapture(dir / "a" / "mapping");
  const Camera& cam = mapping.Sensor("cam0").camera;
  EXPECT_EQ(CameraModelToString(cam.model), "OPENCV");
  EXPECT_TRUE(cam.HasDistortion());
  int lidar = 0;
  for (const auto& r : mapping.records_depth) {
    if (r.sensor_id != "cam0_lidar") continue;
    ++lidar;
    const cv::Mat d = ReadKaptureDepth(RecordPath(dir / "a" / "mapping", r).string(), cam.width, cam.height);
    int rows_with_points = 0;
    for (int y = 0; y < d.rows; ++y) rows_with_points += cv::countNonZero(d.row(y)) > 0;
    EXPECT_EQ(rows_with_points, 16) << r.path;
  }
  EXPECT_EQ(lidar, 6);
  // The GT depth sensor stays the one paired with each image.
  for (const auto& r : mapping.records_camera) EXPECT_EQ(mapping.DepthRecordFor(r)->sensor_id, "cam0_depth");
  fs::remove_all(dir);
}

TEST(SynthOptions, PresetsResolveAndBadOptionsAreRejected) {
  SynthOptions tiny;
  const SynthOptions t = tiny.Resolved();
  EXPECT_EQ(t.width, 320);
  EXPECT_EQ(t.height, 240);
  EXPECT_EQ(t.mapping_frames, 40);
  EXPECT_EQ(t.query_frames, 15);
  std::string why;
  EXPECT_TRUE(t.Check(&why)) << why;
  SynthOptions venue;
  venue.preset = SynthPresetFromString("venue");
  EXPECT_EQ(venue.Resolved().width, 640);
  EXPECT_GE(venue.Resolved().mapping_frames, 200);
  EXPECT_EQ(SynthPresetToString(SynthPresetFromString("small")), "small");
  EXPECT_THROW(SynthPresetFromString("huge"), InputError);

  SynthOptions bad = t;
  bad.motion_blur_samples = 2;
  EXPECT_FALSE(bad.Check(&why));
  EXPECT_NE(why.find("motion_blur_samples"), std::string::npos);
  bad = t;
  bad.mapping_people = bad.people + 1;
  EXPECT_FALSE(bad.Check(&why));
  bad = t;
  bad.hall_length = 5;
  EXPECT_FALSE(bad.Check(&why));

  // Bad options throw before anything is written.
  const fs::path dir = test::MakeTempDir("synth_bad");
  SynthOptions o;
  o.train_fps = 500;
  EXPECT_THROW(GenerateSyntheticVenue(o, dir / "out"), InputError);
  EXPECT_FALSE(fs::exists(dir / "out"));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace dnd
