// Ground-truth checks of the synthetic venue on one `tiny` dataset: layout,
// depth against the analytic geometry of scene.json, depth consistency between
// frames, masks against an independent signed-distance model of the people,
// feet on the floor, SIFT richness.
#include "datasets/synth_venue.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "core/depth_io.h"
#include "core/features.h"
#include "datasets/kapture.h"
#include "datasets/synth/synth_scene.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

using Vec3 = Eigen::Vector3d;
constexpr double kInf = std::numeric_limits<double>::infinity();

struct Plane {
  int axis;
  double offset;
  Vec3 min, max;
};
struct Box {
  Vec3 min, max;
};

Vec3 JsonVec(const nlohmann::json& j) { return Vec3(j[0].get<double>(), j[1].get<double>(), j[2].get<double>()); }

class SynthTinyTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(test::MakeTempDir("synth_tiny") / "data");
    options_ = new SynthOptions();
    options_->preset = SynthPreset::kTiny;
    options_->seed = 7;
    options_->train_depth = true;
    summary_ = new SynthSummary(GenerateSyntheticVenue(*options_, *dir_));
    std::ifstream in(*dir_ / "scene.json");
    scene_json_ = new nlohmann::json(nlohmann::json::parse(in));
    for (const auto& p : (*scene_json_)["planes"])
      planes_.push_back({p["axis"].get<int>(), p["offset"].get<double>(), JsonVec(p["min"]), JsonVec(p["max"])});
    for (const auto& b : (*scene_json_)["boxes"]) boxes_.push_back({JsonVec(b["min"]), JsonVec(b["max"])});
    scene_ = new synth::SynthScene(synth::BuildSynthScene(options_->Resolved()));
  }
  static void TearDownTestSuite() {
    fs::remove_all(dir_->parent_path());
    delete dir_;
    delete options_;
    delete summary_;
    delete scene_json_;
    delete scene_;
  }

  // Nearest static surface along x = o + t d (t = z-depth when d's camera z is 1),
  // from scene.json alone.
  static double AnalyticDepth(const Vec3& o, const Vec3& d) {
    double best = kInf;
    for (const Plane& p : planes_) {
      if (d[p.axis] == 0) continue;
      const double t = (p.offset - o[p.axis]) / d[p.axis];
      if (t <= 0 || t >= best) continue;
      const Vec3 x = o + t * d;
      bool inside = true;
      for (int k = 0; k < 3; ++k)
        if (k != p.axis && (x[k] < p.min[k] - 1e-9 || x[k] > p.max[k] + 1e-9)) inside = false;
      if (inside) best = t;
    }
    for (const Box& b : boxes_) {
      double t0 = 0, t1 = kInf;
      bool miss = false;
      for (int k = 0; k < 3 && !miss; ++k) {
        if (d[k] == 0) {
          if (o[k] < b.min[k] || o[k] > b.max[k]) miss = true;
          continue;
        }
        double ta = (b.min[k] - o[k]) / d[k], tb = (b.max[k] - o[k]) / d[k];
        if (ta > tb) std::swap(ta, tb);
        t0 = std::max(t0, ta);
        t1 = std::min(t1, tb);
      }
      if (!miss && t0 <= t1 && t0 > 0 && t0 < best) best = t0;
    }
    return best;
  }

  static Kapture Read(const std::string& part) { return ReadKapture(*dir_ / part); }

  static fs::path* dir_;
  static SynthOptions* options_;
  static SynthSummary* summary_;
  static nlohmann::json* scene_json_;
  static synth::SynthScene* scene_;
  static std::vector<Plane> planes_;
  static std::vector<Box> boxes_;
};

fs::path* SynthTinyTest::dir_ = nullptr;
SynthOptions* SynthTinyTest::options_ = nullptr;
SynthSummary* SynthTinyTest::summary_ = nullptr;
nlohmann::json* SynthTinyTest::scene_json_ = nullptr;
synth::SynthScene* SynthTinyTest::scene_ = nullptr;
std::vector<Plane> SynthTinyTest::planes_;
std::vector<Box> SynthTinyTest::boxes_;

// Signed distance from x to a body part (negative inside).
double PartDistance(const synth::PersonState& p, const synth::BodyPart& part, const Vec3& x) {
  switch (part.shape) {
    case synth::BodyShape::kSphere:
      return (x - part.a).norm() - part.radius;
    case synth::BodyShape::kCapsule: {
      const Vec3 ba = part.b - part.a;
      const double s = std::clamp((x - part.a).dot(ba) / ba.squaredNorm(), 0.0, 1.0);
      return (x - part.a - s * ba).norm() - part.radius;
    }
    case synth::BodyShape::kBox: {
      const Vec3 r = x - part.a;
      const Vec3 l(r.x() * p.cos_heading + r.y() * p.sin_heading, -r.x() * p.sin_heading + r.y() * p.cos_heading,
                   r.z());
      const Vec3 q = l.cwiseAbs() - part.b;
      return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0);
    }
  }
  return kInf;
}

double PersonDistance(const synth::PersonState& p, const Vec3& x) {
  double d = kInf;
  for (const auto& part : p.parts) d = std::min(d, PartDistance(p, part, x));
  return d;
}

TEST_F(SynthTinyTest, WritesTheDatasetLayout) {
  const Kapture mapping = Read("mapping"), query = Read("query"), gt = Read("query_gt"), train = Read("train");
  EXPECT_EQ(mapping.records_camera.size(), 40u);
  EXPECT_EQ(mapping.records_depth.size(), 40u);
  EXPECT_EQ(mapping.trajectories.size(), 40u);
  EXPECT_EQ(query.records_camera.size(), 15u);
  EXPECT_FALSE(query.HasTrajectories());
  EXPECT_FALSE(query.HasDepth());
  EXPECT_EQ(gt.trajectories.size(), 15u);
  EXPECT_EQ(gt.records_depth.size(), 15u);
  EXPECT_EQ(train.records_camera.size(), 40u);
  EXPECT_FALSE(train.HasDepth());
  // --train-depth: the train frames' GT depth, one record per image, in train_gt/.
  const Kapture train_gt = Read("train_gt");
  ASSERT_EQ(train_gt.records_camera.size(), 40u);
  EXPECT_EQ(train_gt.records_depth.size(), 40u);
  for (const auto& r : train_gt.records_camera) {
    const KaptureRecord* d = train_gt.DepthRecordFor(r);
    ASSERT_NE(d, nullptr) << r.path;
    EXPECT_TRUE(fs::exists(RecordPath(*dir_ / "train_gt", *d))) << d->path;
    EXPECT_TRUE(train_gt.CamFromWorld(r).has_value());
  }
  EXPECT_EQ(mapping.Sensor("cam0").camera.width, 320);
  EXPECT_EQ(mapping.Sensor("cam0").camera.height, 240);
  EXPECT_EQ(CameraModelToString(query.Sensor("cam0").camera.model), "PINHOLE");
  EXPECT_EQ(mapping.Sensor("cam0_depth").type, "depth");
  for (const auto& r : mapping.records_camera) {
    const KaptureRecord* d = mapping.DepthRecordFor(r);
    ASSERT_NE(d, nullptr) << r.path;
    EXPECT_EQ(d->path, DepthPathForImage(r.path));
    EXPECT_TRUE(fs::exists(RecordPath(*dir_ / "mapping", r))) << r.path;
    EXPECT_TRUE(fs::exists(RecordPath(*dir_ / "mapping", *d))) << d->path;
  }
  for (const auto& r : query.records_camera) {
    EXPECT_TRUE(fs::exists(RecordPath(*dir_ / "query", r)));
    EXPECT_TRUE(fs::exists(MaskPath(*dir_ / "query_gt", r.path)));
    EXPECT_TRUE(gt.CamFromWorld(r).has_value());
  }
  // Train: sequences are the first path component, timestamps increase at 15 fps.
  std::map<std::string, std::vector<int64_t>> seqs;
  for (const auto& r : train.records_camera) {
    seqs[r.path.substr(0, r.path.find('/'))].push_back(r.timestamp);
    EXPECT_TRUE(fs::exists(MaskPath(*dir_ / "train", r.path)));
    EXPECT_TRUE(train.CamFromWorld(r).has_value());
  }
  ASSERT_EQ(seqs.size(), 2u);
  for (auto& [name, ts] : seqs) {
    ASSERT_EQ(ts.size(), 20u) << name;
    std::sort(ts.begin(), ts.end());
    for (size_t i = 1; i < ts.size(); ++i) EXPECT_NEAR(ts[i] - ts[i - 1], 1e6 / 15, 1.0);
  }
  EXPECT_EQ((*scene_json_)["up"], nlohmann::json({0, 0, 1}));
  EXPECT_EQ((*scene_json_)["floor_z"].get<double>(), 0.0);
  EXPECT_EQ((*scene_json_)["frames"].size(), 95u);
}

TEST_F(SynthTinyTest, CrowdIsPresentInQueries) {
  std::cout << summary_->OneLine() << "\n";
  EXPECT_GE(summary_->query_frames_with_people_percent, 60.0);
  EXPECT_GT(summary_->query_person_pixels_percent, 1.0);
  EXPECT_GT(summary_->train_person_pixels_percent, 1.0);
}

// GT depth equals the nearest analytic plane/box of scene.json on background
// pixels, and a person pixel is nearer than the static scene behind it.
TEST_F(SynthTinyTest, DepthMatchesSceneGeometry) {
  for (const auto& [part, mask_part] : {std::pair<std::string, std::string>{"mapping", "mapping"},
                                        {"query_gt", "query_gt"}, {"train_gt", "train"}}) {
    const Kapture k = Read(part);
    const Camera& cam = k.Sensor("cam0").camera;
    int64_t checked = 0, agree = 0, person = 0, person_in_front = 0;
    for (size_t i = 0; i < k.records_camera.size(); i += 3) {
      const KaptureRecord& r = k.records_camera[i];
      const Rigid3d pose = *k.CamFromWorld(r);
      const cv::Mat depth =
          ReadKaptureDepth(RecordPath(*dir_ / part, *k.DepthRecordFor(r)).string(), cam.width, cam.height);
      const cv::Mat mask = ReadMask16(MaskPath(*dir_ / mask_part, r.path).string());
      const Vec3 o = CameraCenterInWorld(pose);
      const Eigen::Matrix3d world_R = pose.RotationMatrix().transpose();
      for (int y = 0; y < cam.height; y += 2)
        for (int x = 0; x < cam.width; x += 2) {
          const Vec3 n = cam.CamFromImg(Eigen::Vector2d(x, y));
          const Vec3 d = world_R * (n / n.z());
          const double analytic = AnalyticDepth(o, d);
          const double gt = depth.at<float>(y, x);
          if (mask.at<uint16_t>(y, x) == 0) {
            ++checked;
            agree += std::abs(gt - analytic) < 1e-4;
          } else {
            ++person;
            person_in_front += gt < analytic - 1e-4;
          }
        }
    }
    ASSERT_GT(checked, 10000) << part;
    EXPECT_GE(static_cast<double>(agree) / checked, 0.999) << part << ": " << agree << "/" << checked;
    EXPECT_EQ(person_in_front, person) << part;
  }
}

// Warping frame A's depth into frame B with the GT poses reproduces B's depth on
// static, mutually visible pixels to < 1 mm.
TEST_F(SynthTinyTest, DepthIsConsistentAcrossFrames) {
  const Kapture k = Read("mapping");
  const Camera& cam = k.Sensor("cam0").camera;
  const Eigen::Matrix3d K = cam.CalibrationMatrix();
  int64_t inside = 0, visible = 0, within_1mm = 0;
  std::vector<double> errors;
  for (size_t i = 0; i + 1 < k.records_camera.size(); i += 4) {
    const KaptureRecord& ra = k.records_camera[i];
    const KaptureRecord& rb = k.records_camera[i + 1];
    const Rigid3d pa = *k.CamFromWorld(ra), pb = *k.CamFromWorld(rb);
    const cv::Mat da =
        ReadKaptureDepth(RecordPath(*dir_ / "mapping", *k.DepthRecordFor(ra)).string(), cam.width, cam.height);
    const cv::Mat db =
        ReadKaptureDepth(RecordPath(*dir_ / "mapping", *k.DepthRecordFor(rb)).string(), cam.width, cam.height);
    const cv::Mat ma = ReadMask16(MaskPath(*dir_ / "mapping", ra.path).string());
    const cv::Mat mb = ReadMask16(MaskPath(*dir_ / "mapping", rb.path).string());
    const Rigid3d b_from_a = pb * pa.Inverse();
    for (int y = 0; y < cam.height; y += 2)
      for (int x = 0; x < cam.width; x += 2) {
        if (ma.at<uint16_t>(y, x)) continue;
        const Vec3 pa_cam = cam.CamFromImg(Eigen::Vector2d(x, y)) * da.at<float>(y, x);
        const Vec3 pb_cam = b_from_a * pa_cam;
        if (pb_cam.z() < 0.1) continue;
        const Vec3 uv = K * (pb_cam / pb_cam.z());
        const int x0 = static_cast<int>(std::floor(uv.x())), y0 = static_cast<int>(std::floor(uv.y()));
        if (x0 < 0 || y0 < 0 || x0 + 1 >= cam.width || y0 + 1 >= cam.height) continue;
        // Inverse depth is affine in the image on a plane (pinhole): interpolate it
        // bilinearly where the 2x2 neighbourhood lies on one plane.
        double inv[4];
        bool person = false;
        for (int c = 0; c < 4; ++c) {
          inv[c] = 1.0 / db.at<float>(y0 + c / 2, x0 + c % 2);
          person |= mb.at<uint16_t>(y0 + c / 2, x0 + c % 2) != 0;
        }
        if (person || std::abs(inv[0] + inv[3] - inv[1] - inv[2]) > 1e-6) continue;
        ++inside;
        const double fx = uv.x() - x0, fy = uv.y() - y0;
        const double inv_b = (inv[0] * (1 - fx) + inv[1] * fx) * (1 - fy) + (inv[2] * (1 - fx) + inv[3] * fx) * fy;
        const double err = std::abs(1.0 / inv_b - pb_cam.z());
        if (err > 0.05) continue;  // occluded in B: not mutually visible
        ++visible;
        within_1mm += err < 1e-3;
        errors.push_back(err);
      }
  }
  ASSERT_GT(inside, 5000);
  EXPECT_GT(static_cast<double>(visible) / inside, 0.8);
  EXPECT_GE(static_cast<double>(within_1mm) / visible, 0.999) << within_1mm << "/" << visible;
  std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
  EXPECT_LT(errors[errors.size() / 2], 1e-4);
}

// A pixel is labelled k exactly when person k is the nearest surface: its 3D
// point lies on person k's body (signed distance ~ 0) and no body is crossed
// before it; background pixels see no body in front of the static surface.
TEST_F(SynthTinyTest, MasksAreExactlyWherePeopleAreNearest) {
  const Kapture k = Read("query_gt");
  const Camera& cam = k.Sensor("cam0").camera;
  int64_t person_pixels = 0, person_ok = 0, background = 0, background_ok = 0;
  for (size_t i = 0; i < k.records_camera.size(); i += 2) {
    const KaptureRecord& r = k.records_camera[i];
    const Rigid3d pose = *k.CamFromWorld(r);
    const cv::Mat depth =
        ReadKaptureDepth(RecordPath(*dir_ / "query_gt", *k.DepthRecordFor(r)).string(), cam.width, cam.height);
    const cv::Mat mask = ReadMask16(MaskPath(*dir_ / "query_gt", r.path).string());
    const Vec3 o = CameraCenterInWorld(pose);
    // The frame's clock from scene.json.
    double time_s = -1;
    for (const auto& f : (*scene_json_)["frames"])
      if (f["part"] == "query" && f["image"] == r.path) time_s = f["time_s"].get<double>();
    ASSERT_GE(time_s, 0) << r.path;
    const auto people = synth::PeopleAt(*scene_, time_s, scene_->options.people, o);
    std::map<int, const synth::PersonState*> by_id;
    for (const auto& p : people) by_id[p.id] = &p;
    const Eigen::Matrix3d world_R = pose.RotationMatrix().transpose();
    for (int y = 1; y < cam.height; y += 3)
      for (int x = 1; x < cam.width; x += 3) {
        const Vec3 n = cam.CamFromImg(Eigen::Vector2d(x, y));
        const Vec3 d = world_R * (n / n.z());
        const double gt = depth.at<float>(y, x);
        const int id = mask.at<uint16_t>(y, x);
        // Sphere-trace the people up to just before the surface. A ray that only
        // grazes a body (comes within 0.1 mm without entering it) is not a crossing.
        const double unit = d.norm();
        double t = 0.05;
        bool crossed = false;
        auto distance = [&](double tt) {
          double s = kInf;
          for (const auto& p : people) s = std::min(s, PersonDistance(p, o + tt * d));
          return s;
        };
        while (t < gt - 2e-3 && !crossed) {
          const double s = distance(t);
          if (s >= 1e-4) {
            t += s / unit;
            continue;
          }
          for (double step = 0; step < 0.01 && t + step / unit < gt - 2e-3; step += 2e-4)
            if (distance(t + step / unit) < -2e-4) crossed = true;
          t += 0.01 / unit;
        }
        if (id) {
          ++person_pixels;
          ASSERT_TRUE(by_id.count(id)) << "mask id " << id << " not in frame " << r.path;
          person_ok += !crossed && std::abs(PersonDistance(*by_id[id], o + gt * d)) < 2e-3;
        } else {
          ++background;
          background_ok += !crossed;
        }
      }
  }
  ASSERT_GT(person_pixels, 200);
  EXPECT_GE(static_cast<double>(person_ok) / person_pixels, 0.995) << person_ok << "/" << person_pixels;
  EXPECT_GE(static_cast<double>(background_ok) / background, 0.9995) << background_ok << "/" << background;
}

// Every body rests on the floor (its lowest point is z = 0) at any time, and in
// the images the lowest visible pixel of a person is a point at floor level
// whose depth equals the floor's depth along that ray.
TEST_F(SynthTinyTest, PeopleStandOnTheFloor) {
  for (const auto& spec : scene_->crowd)
    for (double t : {0.0, 0.37, 1.9, 503.2, 2000.5}) {
      const synth::PersonState s = synth::PersonAt(spec, t);
      double lowest = kInf;
      for (const auto& part : s.parts) {
        if (part.shape == synth::BodyShape::kBox)
          lowest = std::min(lowest, part.a.z() - part.b.z());
        else if (part.shape == synth::BodyShape::kSphere)
          lowest = std::min(lowest, part.a.z() - part.radius);
        else
          lowest = std::min(lowest, std::min(part.a.z(), part.b.z()) - part.radius);
      }
      EXPECT_NEAR(lowest, 0.0, 1e-9) << "person " << spec.id << " at t=" << t;
    }

  // In the images: no person point is below the floor, and a person whose
  // lowest visible point has the floor visible right under it in the image
  // touches the floor there: that pixel's depth equals the floor's depth along its
  // ray (unless the supporting foot is hidden and only the swinging one is seen).
  int checked = 0, touching = 0;
  for (const std::string part : {"mapping", "query_gt"}) {
    const Kapture k = Read(part);
    const Camera& cam = k.Sensor("cam0").camera;
    for (const auto& r : k.records_camera) {
      const Rigid3d pose = *k.CamFromWorld(r);
      const cv::Mat depth =
          ReadKaptureDepth(RecordPath(*dir_ / part, *k.DepthRecordFor(r)).string(), cam.width, cam.height);
      const cv::Mat mask = ReadMask16(MaskPath(*dir_ / part, r.path).string());
      const Vec3 o = CameraCenterInWorld(pose);
      const Eigen::Matrix3d world_R = pose.RotationMatrix().transpose();
      auto ray = [&](int x, int y) {
        const Vec3 n = cam.CamFromImg(Eigen::Vector2d(x, y));
        return Vec3(world_R * (n / n.z()));
      };
      std::map<int, std::pair<double, cv::Point>> lowest;  // id -> (z, pixel)
      for (int y = 0; y < mask.rows; ++y)
        for (int x = 0; x < mask.cols; ++x)
          if (int id = mask.at<uint16_t>(y, x)) {
            const double z = (o + depth.at<float>(y, x) * ray(x, y)).z();
            EXPECT_GT(z, -1e-3) << "person " << id << " below the floor in " << r.path;
            auto it = lowest.find(id);
            if (it == lowest.end() || z < it->second.first) lowest[id] = {z, cv::Point(x, y)};
          }
      // Only people in full view: not touching another person or the image border
      // (otherwise the supporting foot may be hidden and only the swinging one seen).
      std::set<int> partial;
      for (int y = 0; y < mask.rows; ++y)
        for (int x = 0; x < mask.cols; ++x) {
          const int id = mask.at<uint16_t>(y, x);
          if (!id) continue;
          if (x == 0 || y == 0 || x + 1 == mask.cols || y + 1 == mask.rows) partial.insert(id);
          for (const cv::Point nb :
               {cv::Point(x + 1, y), cv::Point(x, y + 1), cv::Point(x - 1, y), cv::Point(x, y - 1)}) {
            if (nb.x < 0 || nb.y < 0 || nb.x >= mask.cols || nb.y >= mask.rows) continue;
            const int other = mask.at<uint16_t>(nb.y, nb.x);
            if (other && other != id) partial.insert(id);
          }
        }
      for (const auto& [id, zp] : lowest) {
        if (partial.count(id)) continue;
        const cv::Point px = zp.second;
        if (px.y + 1 >= mask.rows || mask.at<uint16_t>(px.y + 1, px.x) != 0) continue;
        const Vec3 below = ray(px.x, px.y + 1);
        if (below.z() >= 0 || std::abs(depth.at<float>(px.y + 1, px.x) + o.z() / below.z()) > 1e-3) continue;
        const Vec3 d = ray(px.x, px.y);
        const double gt = depth.at<float>(px.y, px.x), floor_depth = -o.z() / d.z();
        ++checked;
        touching += zp.first < 0.04 && std::abs(gt - floor_depth) < 0.03 + 0.04 * floor_depth;
      }
    }
  }
  EXPECT_GE(checked, 10);
  EXPECT_GE(static_cast<double>(touching) / checked, 0.85) << touching << "/" << checked;
  std::cout << "persons touching the floor where checked: " << touching << "/" << checked << "\n";
}

// SIFT (dnd's RootSIFT front end) finds >= 300 features on >= 90 % of the frames.
TEST_F(SynthTinyTest, SiftFindsEnoughFeatures) {
  std::vector<int> counts;
  for (const std::string part : {"mapping", "query"}) {
    const Kapture k = Read(part);
    for (const auto& r : k.records_camera)
      counts.push_back(
          static_cast<int>(ExtractRootSift(ReadImage(RecordPath(*dir_ / part, r).string())).keypoints.size()));
  }
  std::vector<int> sorted = counts;
  std::sort(sorted.begin(), sorted.end());
  const int enough = static_cast<int>(std::count_if(counts.begin(), counts.end(), [](int c) { return c >= 300; }));
  std::cout << "SIFT per frame over " << counts.size() << " frames: min " << sorted.front() << ", p10 "
            << sorted[sorted.size() / 10] << ", median " << sorted[sorted.size() / 2] << ", max " << sorted.back()
            << "; >= 300 on " << enough << "\n";
  EXPECT_GE(static_cast<double>(enough) / counts.size(), 0.9);
}

}  // namespace
}  // namespace dnd

namespace dnd {
namespace {

// --mapping-fps sets the mapping run's clock only: the robot's loop is the same,
// the people move less between frames, the timestamps follow the rate.
TEST(SynthMappingFps, SetsTheClockNotThePath) {
  SynthOptions options;
  options.preset = SynthPreset::kTiny;
  options.seed = 3;
  const synth::SynthScene one = synth::BuildSynthScene(options.Resolved());
  options.mapping_fps = 4.0;
  const synth::SynthScene four = synth::BuildSynthScene(options.Resolved());
  ASSERT_EQ(one.mapping.size(), four.mapping.size());
  for (size_t i = 0; i < one.mapping.size(); ++i) {
    EXPECT_EQ(one.mapping[i].timestamp, static_cast<int64_t>(i) * 1000000);
    EXPECT_EQ(four.mapping[i].timestamp, static_cast<int64_t>(i) * 250000);
    EXPECT_DOUBLE_EQ(four.mapping[i].time_s, 0.25 * i);
    EXPECT_LT(CenterErrorM(one.mapping[i].cam_from_world, four.mapping[i].cam_from_world), 1e-12);
  }
  EXPECT_DOUBLE_EQ(SynthOptions{}.Resolved().mapping_fps, 1.0);
  options.mapping_fps = 100.0;
  std::string why;
  EXPECT_FALSE(options.Resolved().Check(&why));
  EXPECT_NE(why.find("mapping_fps"), std::string::npos);
}


// --hall-length / --hall-width: the hall, its mapping loop and its walkers grow with
// the size asked for (issue 22's venue that grows, not just its run's density).
TEST(SynthHallSize, TheHallAndItsMappingLoopFollowTheSize) {
  SynthOptions options;
  options.preset = SynthPreset::kTiny;
  options.seed = 3;
  const synth::SynthScene tiny = synth::BuildSynthScene(options.Resolved());
  EXPECT_DOUBLE_EQ(tiny.venue.size.x(), 16.0);
  EXPECT_DOUBLE_EQ(tiny.venue.size.y(), 10.0);
  options.hall_length = 32;
  options.hall_width = 20;
  const synth::SynthScene big = synth::BuildSynthScene(options.Resolved());
  EXPECT_DOUBLE_EQ(big.venue.size.x(), 32.0);
  EXPECT_DOUBLE_EQ(big.venue.size.y(), 20.0);
  // The robot's loop spans the larger hall: its extent grows about in proportion.
  const auto extent = [](const synth::SynthScene& scene) {
    Eigen::AlignedBox2d box;
    for (const auto& frame : scene.mapping) box.extend(frame.cam_from_world.Inverse().translation.head<2>());
    return box.sizes().eval();
  };
  const Eigen::Vector2d small_loop = extent(tiny), big_loop = extent(big);
  EXPECT_GT(big_loop.x(), 1.6 * small_loop.x());
  EXPECT_GT(big_loop.y(), 1.6 * small_loop.y());
  for (const auto& frame : big.mapping) {
    const Eigen::Vector3d center = frame.cam_from_world.Inverse().translation;
    EXPECT_TRUE(big.venue.walkable.contains(center.head<2>())) << center.transpose();
  }
  options.hall_length = 10;  // below the layout's minimum
  std::string why;
  EXPECT_FALSE(options.Resolved().Check(&why));
  EXPECT_NE(why.find("hall"), std::string::npos);
}

}  // namespace
}  // namespace dnd
