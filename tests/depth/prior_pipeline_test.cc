// The per-frame depth pipeline (project, filter occluders, complete) on an
// in-memory map of a room with a person standing in front of the wall, and the
// `dnd depth` command on the same scene.
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "core/depth_io.h"
#include "core/error.h"
#include "datasets/kapture.h"
#include "depth/depth_pipeline.h"
#include "tests/depth/room_scene.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

constexpr int kW = 320, kH = 240;

using test::Room;

Room MakeRoom() { return test::MakeRoom(Camera::Pinhole(kW, kH, 260, 260, 159.5, 119.5), 6000); }

// The room with its floor (z = 0) recorded in the map, as dnd map records it.
Room MakeRoomWithFloor() {
  Room room = MakeRoom();
  room.map.floor_in_world = Plane3d::FromCoefficients({0.0, 0.0, 1.0, 0.0});
  return room;
}

// Nearest fill of the prior with the GT person masks: what the bounds and the prior
// alone do, without a network.
DepthPipelineOptions NearestFillWithGtMasks() {
  DepthPipelineOptions options;
  options.completion.method = CompletionMethod::kNearest;
  options.occluders.source = OccluderMaskSource::kGt;
  return options;
}

double PersonAbsRel(const cv::Mat& pred, const Room& room) {
  double sum = 0;
  int n = 0;
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u)
      if (room.person.at<uint16_t>(v, u)) {
        sum += std::abs(pred.at<float>(v, u) - room.depth.at<float>(v, u)) / room.depth.at<float>(v, u);
        ++n;
      }
  return sum / n;
}

TEST(PriorPipeline, GtMasksRemovePointsBehindThePersonAndGroundContactFillsIt) {
  Room room = MakeRoom();
  // The map's camera gives the floor estimate its up (the map records no floor).
  MapImage image;
  image.name = "room.png";
  image.cam_from_world = room.cam_from_world;
  room.map.images.push_back(image);
  DepthPipelineOptions options;
  options.completion.method = CompletionMethod::kGroundContact;
  options.occluders.source = OccluderMaskSource::kGt;
  const DepthPipeline pipeline(room.map, options);
  EXPECT_EQ(pipeline.floor_source(), "estimated");
  EXPECT_NEAR(pipeline.floor_plane_in_world()->offset(), 0.0, 0.01);
  const DepthFrame frame = pipeline.Run(room.image, room.camera, room.cam_from_world, room.person);
  EXPECT_GT(frame.prior.num_points, 1000);
  // Background points project into the person; the filter removes all of them.
  EXPECT_GT(cv::countNonZero((frame.prior.depth > 0) & (room.person > 0)), 20);
  EXPECT_EQ(cv::countNonZero((frame.filtered.depth > 0) & (room.person > 0)), 0);
  EXPECT_EQ(cv::countNonZero(frame.depth > 0), kW * kH);
  EXPECT_LT(PersonAbsRel(frame.depth, room), 0.03);
  EXPECT_EQ(frame.Summary()["prior_points"], frame.prior.num_points);
  // The person is reported: painted at its contact, (0, 4, 0) in the world, whose
  // z-depth in the camera (1.5 m up, pitched down 10 degrees) is 4 cos 10 + 1.5 sin 10.
  ASSERT_EQ(frame.people.size(), 1u);
  EXPECT_EQ(frame.people[0].instance, 1);
  EXPECT_EQ(frame.people[0].pixels, cv::countNonZero(room.person));
  EXPECT_EQ(frame.people[0].source, "contact");
  const double contact_z = 4 * std::cos(10 * M_PI / 180) + 1.5 * std::sin(10 * M_PI / 180);
  EXPECT_NEAR(frame.people[0].depth_m, contact_z, 0.02 * contact_z);
  EXPECT_EQ(frame.Summary()["people"][0]["source"], "contact");
}

TEST(PriorPipeline, TheMapsCeilingBoundsTheCompletedDepth) {
  // A ceiling at z = 2 m, beneath the top of the room's wall (z = 3): the rays
  // that rise through it before they reach the wall stop there.
  Room room = MakeRoom();
  room.map.ceiling_in_world = Plane3d::FromCoefficients({0.0, 0.0, -1.0, 2.0});
  DepthPipelineOptions options;
  options.completion.method = CompletionMethod::kIpBasic;
  options.occluders.source = OccluderMaskSource::kGt;
  const DepthPipeline bounded(room.map, options);
  ASSERT_TRUE(bounded.ceiling_plane_in_world());
  const DepthFrame frame = bounded.Run(room.image, room.camera, room.cam_from_world, room.person);
  options.ceiling_bound = false;
  const DepthFrame free = DepthPipeline(room.map, options).Run(room.image, room.camera, room.cam_from_world, room.person);
  EXPECT_EQ(free.ceiling_lowered_pixels, 0);
  const Rigid3d world_from_cam = room.cam_from_world.Inverse();
  int above = 0, lowered = 0;
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u) {
      const Eigen::Vector3d ray = room.camera.CamFromImg(Eigen::Vector2d(u, v));
      const double z_free = free.depth.at<float>(v, u), z = frame.depth.at<float>(v, u);
      const double height_free = (world_from_cam * (ray * z_free)).z();
      if (height_free > 2.0 + 1e-3) {
        ++above;
        EXPECT_NEAR((world_from_cam * (ray * z)).z(), 2.0, 1e-3) << v << "," << u;
      } else {
        EXPECT_EQ(z, z_free) << v << "," << u;
      }
      lowered += z < z_free;
    }
  EXPECT_GT(above, kW * 10);  // the wall above 2 m fills more than 10 rows
  EXPECT_EQ(frame.ceiling_lowered_pixels, lowered);
  EXPECT_EQ(frame.Summary()["ceiling_lowered_pixels"], lowered);
}

TEST(PriorPipeline, TheMapsFloorBoundsTheCompletedDepthWhereTheMapShowsTheFloor) {
  // A sparse prior (300 of the map's points): nearest fill gives floor pixels beside
  // the wall the wall's depth, which lies beneath the floor there.
  const Room room = MakeRoomWithFloor();
  DepthPipelineOptions options = NearestFillWithGtMasks();
  options.prior_budget.max_points = 300;
  const DepthPipeline bounded(room.map, options);
  ASSERT_GT(bounded.floor_support().NumCells(), 100u);  // the room's 8 x 7.5 m of floor points
  const DepthFrame frame = bounded.Run(room.image, room.camera, room.cam_from_world, room.person);
  options.floor_bound = false;
  const DepthPipeline unbounded(room.map, options);
  EXPECT_EQ(unbounded.floor_support().NumCells(), 0u);
  const DepthFrame free = unbounded.Run(room.image, room.camera, room.cam_from_world, room.person);
  EXPECT_EQ(free.floor_lowered_pixels, 0);
  const Rigid3d world_from_cam = room.cam_from_world.Inverse();
  int below = 0, lowered = 0;
  double error_free = 0, error_bounded = 0;
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u) {
      const Eigen::Vector3d ray = room.camera.CamFromImg(Eigen::Vector2d(u, v));
      const double z_free = free.depth.at<float>(v, u), z = frame.depth.at<float>(v, u);
      const Eigen::Vector3d point_free = world_from_cam * (ray * z_free);
      const Eigen::Vector3d centre = world_from_cam * Eigen::Vector3d::Zero();
      // Where the ray meets the floor: inside the mapped floor (x in [-4, 4], y in [0.5, 8]).
      const Eigen::Vector3d hit = centre + (point_free - centre) * (centre.z() / (centre.z() - point_free.z()));
      const bool on_mapped_floor = std::abs(hit.x()) < 3.9 && hit.y() > 0.6 && hit.y() < 7.9;
      const double tolerance = FloorSupportOptions().tolerance_m;
      if (point_free.z() < -tolerance - 1e-3 && on_mapped_floor) {
        ++below;
        EXPECT_NEAR((world_from_cam * (ray * z)).z(), 0.0, 1e-3) << v << "," << u;
      } else if (point_free.z() >= -tolerance + 1e-3) {
        // Above the floor or within its tolerance: kept, but for float rounding.
        EXPECT_NEAR(z, z_free, 1e-3 * z_free) << v << "," << u;
      }
      lowered += z < z_free;
      const double truth = room.depth.at<float>(v, u);
      error_free += std::abs(z_free - truth) / truth;
      error_bounded += std::abs(z - truth) / truth;
    }
  EXPECT_GT(below, 100);
  EXPECT_EQ(frame.floor_lowered_pixels, lowered);
  EXPECT_EQ(frame.Summary()["floor_lowered_pixels"], lowered);
  EXPECT_LT(error_bounded, error_free);
}

TEST(PriorPipeline, AppearanceMasksFindThePersonWithoutGroundTruth) {
  const Room room = MakeRoom();
  DepthPipelineOptions options;
  options.completion.method = CompletionMethod::kIpBasic;
  options.occluders.source = OccluderMaskSource::kAppearance;
  const DepthPipeline pipeline(room.map, options);
  const DepthFrame frame = pipeline.Run(room.image, room.camera, room.cam_from_world);
  const int inside = cv::countNonZero((frame.prior.depth > 0) & (room.person > 0));
  const int inside_kept = cv::countNonZero((frame.filtered.depth > 0) & (room.person > 0));
  const int outside = cv::countNonZero((frame.prior.depth > 0) & (room.person == 0));
  const int outside_removed = cv::countNonZero(frame.filtered.removed & (room.person == 0));
  EXPECT_LT(inside_kept, 0.1 * inside);
  EXPECT_LT(outside_removed, 0.05 * outside);

  // The points behind the person pull IP-Basic to the wall when they stay.
  options.occluders.source = OccluderMaskSource::kNone;
  const DepthPipeline unfiltered(room.map, options);
  const DepthFrame raw = unfiltered.Run(room.image, room.camera, room.cam_from_world);
  EXPECT_LT(PersonAbsRel(frame.depth, room), PersonAbsRel(raw.depth, room));
}

TEST(PriorPipeline, PointBudgetThinsThePriorToWholeMapPointsBeforeTheOccluderFilter) {
  const Room room = MakeRoom();
  DepthPipelineOptions options = NearestFillWithGtMasks();
  options.prior_budget.max_points = 100;
  options.prior_budget.seed = 7;
  const DepthPipeline pipeline(room.map, options);
  const DepthFrame a = pipeline.Run(room.image, room.camera, room.cam_from_world, room.person);
  EXPECT_EQ(a.prior.num_points, 100);
  std::set<int> ids;
  for (int i = 0; i < kW * kH; ++i)
    if (a.prior.depth.at<float>(i) > 0) ids.insert(a.prior.point_id.at<int32_t>(i));
  EXPECT_EQ(ids.size(), 100u);
  // The filter and the completion see only the budgeted points.
  EXPECT_EQ(cv::countNonZero((a.filtered.depth > 0) & (a.prior.depth == 0)), 0);
  EXPECT_EQ(cv::countNonZero((a.filtered.depth > 0) & (room.person > 0)), 0);
  EXPECT_EQ(cv::countNonZero(a.depth > 0), kW * kH);
  // Seeded: the same seed gives the same subset, another seed another one; a
  // per-frame budget replaces the options' (0 keeps every point).
  const DepthFrame b = pipeline.Run(room.image, room.camera, room.cam_from_world, room.person);
  EXPECT_EQ(cv::countNonZero(a.prior.depth != b.prior.depth), 0);
  const DepthFrame c = pipeline.Run(room.image, room.camera, room.cam_from_world, room.person, PriorBudget{100, 8});
  EXPECT_EQ(c.prior.num_points, 100);
  EXPECT_GT(cv::countNonZero(a.prior.depth != c.prior.depth), 0);
  const DepthFrame all = pipeline.Run(room.image, room.camera, room.cam_from_world, room.person, PriorBudget{});
  EXPECT_GT(all.prior.num_points, 1000);

  options.prior_budget.max_points = -1;
  std::string why;
  EXPECT_FALSE(options.Check(&why));
  EXPECT_THROW(DepthPipeline(room.map, options), InputError);
}

TEST(PriorPipeline, WrongImageSizeIsAnInputError) {
  const Room room = MakeRoom();
  DepthPipelineOptions options;
  options.completion.method = CompletionMethod::kNearest;
  const DepthPipeline pipeline(room.map, options);
  EXPECT_THROW(pipeline.Run(cv::Mat(10, 10, CV_8UC3), room.camera, room.cam_from_world), InputError);
}

TEST(PriorPipeline, PipelinesOverOneSharedReprojectorGiveTheSameDepth) {
  // A pool of pipelines serving one map shares its prepared map: each gives what a
  // pipeline that prepared the map itself gives, byte for byte.
  const Room room = MakeRoom();
  DepthPipelineOptions options = NearestFillWithGtMasks();
  const auto reprojector = std::make_shared<const MapReprojector>(room.map);
  const DepthPipeline own(room.map, options), first(reprojector, options), second(reprojector, options);
  const DepthFrame expected = own.Run(room.image, room.camera, room.cam_from_world, room.person);
  ASSERT_GT(cv::countNonZero(expected.prior.depth), 1000);
  for (const DepthPipeline* pipeline : {&first, &second}) {
    const DepthFrame frame = pipeline->Run(room.image, room.camera, room.cam_from_world, room.person);
    EXPECT_EQ(cv::countNonZero(frame.prior.depth != expected.prior.depth), 0);
    EXPECT_EQ(cv::countNonZero(frame.depth != expected.depth), 0);
  }
  EXPECT_THROW(DepthPipeline(std::shared_ptr<const MapReprojector>(), options), InputError);
}

TEST(PriorPipeline, PipelinesOfOneMapShareItsFloorCellsAndPixelRays) {
  // A service's pool of pipelines over one map builds the floor cells (O(points)) and
  // a distorted camera's rays (~80 ms) once, with the map, not once per pipeline.
  const Room room = MakeRoomWithFloor();
  DepthPipelineOptions options = NearestFillWithGtMasks();
  const auto reprojector = std::make_shared<const MapReprojector>(room.map);
  const DepthPipeline first(reprojector, options), second(reprojector, options);
  ASSERT_GT(first.floor_support().NumCells(), 100u);
  EXPECT_EQ(&first.floor_support(), &second.floor_support());
  // Other options get their own cells; the pipeline that prepared its own map too.
  options.floor_support.min_points = 1000000;
  const DepthPipeline strict(reprojector, options);
  EXPECT_EQ(strict.floor_support().NumCells(), 0u);
  FloorSupportOptions bad;
  bad.cell_m = -1;
  EXPECT_THROW(reprojector->FloorSupportFor(*room.map.floor_in_world, bad), InputError);

  Camera distorted = room.camera;
  distorted.model = CameraModel::kOpenCV;
  distorted.params = {room.camera.params[0], room.camera.params[1], room.camera.params[2], room.camera.params[3],
                      0.1, -0.05, 0.001, 0.001};
  const cv::Mat rays = reprojector->PixelRays(distorted);
  EXPECT_EQ(rays.data, reprojector->PixelRays(distorted).data);  // kept, not recomputed
  EXPECT_EQ(cv::norm(rays, PixelRays(distorted), cv::NORM_INF), 0.0);
  EXPECT_NE(rays.data, reprojector->PixelRays(room.camera).data);
}

// Writes the room as map bundle + query kapture + GT masks + poses file.
struct Files {
  fs::path root, map, query, gt, poses;
};

Files WriteRoom(const Room& room) {
  Files f;
  f.root = test::MakeTempDir("cmd_depth");
  f.map = f.root / "map";
  f.query = f.root / "query";
  f.gt = f.root / "query_gt";
  f.poses = f.root / "est.txt";
  MapBundle map = room.map;
  map.cameras["cam0"] = room.camera;
  map.info = {{"source", "test"}};
  map.Save(f.map);
  Kapture query;
  KaptureSensor sensor;
  sensor.id = "cam0";
  sensor.name = "cam0";
  sensor.camera = room.camera;
  query.sensors["cam0"] = sensor;
  for (int64_t t : {0, 1}) {
    const KaptureRecord record{t, "cam0", "cam0/" + std::to_string(t) + ".png"};
    query.records_camera.push_back(record);
    WriteImage(RecordPath(f.query, record).string(), room.image);
    WriteMask16(MaskPath(f.gt, record.path).string(), room.person);
  }
  WriteKapture(f.query, query);
  const Eigen::Quaterniond& q = room.cam_from_world.rotation;
  const Eigen::Vector3d& t = room.cam_from_world.translation;
  // Only frame 0 has a pose: frame 1 must be skipped.
  WriteTextFile(f.poses, "# timestamp, device_id, qw, qx, qy, qz, tx, ty, tz\n" +
                             std::to_string(0) + ", cam0, " + std::to_string(q.w()) + ", " + std::to_string(q.x()) +
                             ", " + std::to_string(q.y()) + ", " + std::to_string(q.z()) + ", " +
                             std::to_string(t.x()) + ", " + std::to_string(t.y()) + ", " + std::to_string(t.z()) + "\n");
  return f;
}

TEST(PriorCmdDepth, WritesKaptureDepthAndPreviews) {
  if (!fs::exists(test::DndBinary())) GTEST_SKIP() << "dnd binary not built";
  const Room room = MakeRoom();
  const Files f = WriteRoom(room);
  const fs::path pred = f.root / "pred";
  std::string output;
  const int rc = test::RunCommand(test::DndBinary().string() + " depth --map " + f.map.string() + " --input " +
                                      f.query.string() + " --poses " + f.poses.string() + " --out " + pred.string() +
                                      " --method ground-contact --masks gt --gt " + f.gt.string() + " --threads 2",
                                  &output);
  ASSERT_EQ(rc, 0) << output;
  const Kapture out = ReadKapture(pred);
  ASSERT_EQ(out.records_depth.size(), 1u);
  EXPECT_EQ(out.records_depth[0].path, DepthPathForImage("cam0/0.png"));
  EXPECT_EQ(out.Sensor("cam0_depth").camera.width, kW);
  const cv::Mat depth = ReadKaptureDepth(RecordPath(pred, out.records_depth[0]).string(), kW, kH);
  EXPECT_EQ(cv::countNonZero(depth > 0), kW * kH);
  EXPECT_LT(PersonAbsRel(depth, room), 0.03);
  EXPECT_TRUE(fs::exists(pred / "preview" / "cam0/0.png.png"));
  EXPECT_TRUE(fs::exists(pred / "depth_log.json"));
}

TEST(PriorCmdDepth, BadInputFailsCleanly) {
  if (!fs::exists(test::DndBinary())) GTEST_SKIP() << "dnd binary not built";
  const Room room = MakeRoom();
  const Files f = WriteRoom(room);
  const fs::path pred = f.root / "pred";
  std::string output;
  const std::string base = test::DndBinary().string() + " depth --input " + f.query.string() + " --poses " +
                           f.poses.string() + " --out " + pred.string();
  EXPECT_EQ(test::RunCommand(base + " --method nearest --map " + (f.root / "nomap").string(), &output), 2) << output;
  EXPECT_NE(output.find("nomap"), std::string::npos);
  EXPECT_EQ(test::RunCommand(base + " --method nearest --map " + f.map.string() + " --masks gt", &output), 2) << output;
  EXPECT_EQ(test::RunCommand(base + " --map " + f.map.string() + " --method warp", &output), 2) << output;
  WriteTextFile(f.root / "bad.txt", "0, cam0, 1, 0, 0\n");
  EXPECT_EQ(test::RunCommand(test::DndBinary().string() + " depth --map " + f.map.string() + " --input " +
                                 f.query.string() + " --poses " + (f.root / "bad.txt").string() + " --out " +
                                 pred.string(),
                             &output),
            2)
      << output;
  EXPECT_NE(output.find("bad.txt:1"), std::string::npos) << output;
  EXPECT_FALSE(fs::exists(pred));  // nothing half-written
}

}  // namespace
}  // namespace dnd
