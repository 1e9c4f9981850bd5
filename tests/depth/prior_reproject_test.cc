// MapReprojector against analytic answers: points on known planes at known poses,
// and its visibility tests on small scenes whose visible points are known.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "core/error.h"
#include "depth/internal/map_visibility.h"
#include "depth/reproject_map.h"

namespace dnd {
namespace {

Rigid3d SomePose() {
  // An arbitrary but fixed cam_from_world.
  const Eigen::Quaterniond q(Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.2, 1.0, -0.4).normalized()));
  return Rigid3d(q, Eigen::Vector3d(0.5, -0.2, 1.3));
}

// Map whose points, in the camera frame of `cam_from_world`, lie on the plane
// z = z0 + slope * x over a grid.
MapBundle PlaneMap(const Rigid3d& cam_from_world, double z0, double slope, double step) {
  MapBundle map;
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  for (double xn = -0.8; xn <= 0.8; xn += step)
    for (double yn = -0.6; yn <= 0.6; yn += step) {
      // Point on the ray (xn, yn, 1) and on the plane: z = z0 / (1 - slope * xn).
      const double z = z0 / (1 - slope * xn);
      MapPoint p;
      p.point_in_world = (world_from_cam * Eigen::Vector3d(xn * z, yn * z, z)).cast<float>();
      p.color << 200, 100, 50;
      map.points.push_back(p);
    }
  return map;
}

double AnalyticPlaneDepth(const Camera& camera, int u, int v, double z0, double slope) {
  const Eigen::Vector3d ray = camera.CamFromImg(Eigen::Vector2d(u, v));
  return z0 / (1 - slope * ray.x());
}

TEST(PriorReproject, TiltedPlaneGivesAnalyticDepth) {
  const Camera camera = Camera::Pinhole(320, 240, 250, 250, 159.5, 119.5);
  const Rigid3d pose = SomePose();
  const MapBundle map = PlaneMap(pose, 3.0, 0.4, 0.004);
  const SparsePrior prior = MapReprojector(map).Reproject(camera, pose);
  int valid = 0;
  double max_error = 0;
  for (int v = 0; v < camera.height; ++v)
    for (int u = 0; u < camera.width; ++u) {
      const float d = prior.depth.at<float>(v, u);
      if (d == 0) continue;
      ++valid;
      EXPECT_EQ(prior.mask.at<uint8_t>(v, u), 255);
      max_error = std::max(max_error, std::abs(d - AnalyticPlaneDepth(camera, u, v, 3.0, 0.4)));
    }
  EXPECT_GT(valid, 0.9 * camera.width * camera.height);  // 1 px grid spacing, splat 1: nearly full
  EXPECT_LT(max_error, 0.02);  // a splat moves a depth by at most ~1.5 px along the slope
  EXPECT_GT(prior.num_points, 1000);
  // Colour of the winning point, stored BGR.
  const cv::Vec3b c = prior.color.at<cv::Vec3b>(120, 160);
  EXPECT_EQ(c, cv::Vec3b(50, 100, 200));
}

TEST(PriorReproject, ZBufferKeepsNearest) {
  const Camera camera = Camera::Pinhole(64, 48, 50, 50, 31.5, 23.5);
  MapBundle map;
  for (double z : {2.1, 2.0, 2.05}) {  // same ray, near one in the middle of the list
    MapPoint p;
    p.point_in_world = Eigen::Vector3f(0.f, 0.f, static_cast<float>(z));
    map.points.push_back(p);
  }
  ReprojectOptions options;
  options.splat_radius = 0;
  const SparsePrior prior = MapReprojector(map).Reproject(camera, Rigid3d(), options);
  // (0,0,z) projects onto the principal point (31.5, 23.5), rounded to (32, 24).
  EXPECT_FLOAT_EQ(prior.depth.at<float>(24, 32), 2.0f);
  EXPECT_EQ(prior.point_id.at<int>(24, 32), 1);
  EXPECT_EQ(cv::countNonZero(prior.depth), 1);
  EXPECT_EQ(prior.num_points, 1);
}

TEST(PriorReproject, SplatRadiusCoversSquare) {
  const Camera camera = Camera::Pinhole(64, 48, 50, 50, 32, 24);
  MapBundle map;
  MapPoint p;
  p.point_in_world = Eigen::Vector3f(0, 0, 3);
  map.points.push_back(p);
  ReprojectOptions options;
  options.splat_radius = 2;
  const SparsePrior prior = MapReprojector(map).Reproject(camera, Rigid3d(), options);
  EXPECT_EQ(cv::countNonZero(prior.depth), 25);
  EXPECT_FLOAT_EQ(prior.depth.at<float>(22, 30), 3.0f);
}

TEST(PriorReproject, PointsSeenThroughSurfacesAreDropped) {
  const Camera camera = Camera::Pinhole(160, 120, 100, 100, 79.5, 59.5);
  MapBundle map;
  // Front surface at 2 m sampled every 3 px; background at 5 m sampled in the gaps.
  for (int v = 0; v < camera.height; ++v)
    for (int u = 0; u < camera.width; ++u) {
      const bool front = u % 3 == 0 && v % 3 == 0;
      const bool back = u % 3 == 1 && v % 3 == 1;
      if (!front && !back) continue;
      const double z = front ? 2.0 : 5.0;
      const Eigen::Vector3d ray = camera.CamFromImg(Eigen::Vector2d(u, v));
      MapPoint p;
      p.point_in_world = (ray * z).cast<float>();
      map.points.push_back(p);
    }
  ReprojectOptions options;
  options.splat_radius = 0;
  SparsePrior prior = MapReprojector(map).Reproject(camera, Rigid3d(), options);
  double max_depth = 0;
  cv::minMaxLoc(prior.depth, nullptr, &max_depth);
  EXPECT_LT(max_depth, 2.01);
  EXPECT_GT(cv::countNonZero(prior.depth), 2000);  // the front points are kept

  // Control: without the test the background shows through.
  options.see_through_ratio = 100;
  prior = MapReprojector(map).Reproject(camera, Rigid3d(), options);
  cv::minMaxLoc(prior.depth, nullptr, &max_depth);
  EXPECT_GT(max_depth, 4.9);
}

TEST(PriorReproject, DistortedCameraProjectsThroughTheModel) {
  // TUM fr1's FULL_OPENCV calibration.
  const Camera camera = Camera::FromModel("FULL_OPENCV", 640, 480,
                                          {517.3, 516.5, 318.6, 255.3, 0.2624, -0.9531, -0.0054, 0.0026, 1.1633, 0, 0, 0});
  const Rigid3d pose = SomePose();
  const MapBundle map = PlaneMap(pose, 2.5, -0.3, 0.003);
  ReprojectOptions options;
  options.splat_radius = 0;
  const SparsePrior prior = MapReprojector(map).Reproject(camera, pose, options);
  int valid = 0;
  double max_pixel_error = 0, max_depth_error = 0;
  for (int v = 0; v < camera.height; ++v)
    for (int u = 0; u < camera.width; ++u) {
      const int id = prior.point_id.at<int>(v, u);
      if (id < 0) continue;
      ++valid;
      const Eigen::Vector3d point_in_cam = pose * map.points[id].point_in_world.cast<double>();
      const Eigen::Vector2d pixel = camera.ImgFromCam(point_in_cam);
      max_pixel_error = std::max({max_pixel_error, std::abs(pixel.x() - u), std::abs(pixel.y() - v)});
      max_depth_error = std::max(max_depth_error,
                                 std::abs(prior.depth.at<float>(v, u) - AnalyticPlaneDepth(camera, u, v, 2.5, -0.3)));
    }
  EXPECT_GT(valid, 10000);
  EXPECT_LE(max_pixel_error, 0.5 + 1e-6);
  EXPECT_LT(max_depth_error, 0.01);
}

TEST(PriorReproject, PointsOutsideTheFieldOfViewDoNotFoldIn) {
  // Strong barrel distortion: 1 + k1 r^2 nearly vanishes at r ~ 1.8, which would
  // map a point far outside the view onto the image centre.
  const Camera camera = Camera::FromModel("OPENCV", 320, 240, {250, 250, 159.5, 119.5, -0.3, 0, 0, 0});
  MapBundle map;
  MapPoint outside;
  outside.point_in_world = Eigen::Vector3f(1.8f * 2, 0, 2);  // normalised x = 1.8
  map.points.push_back(outside);
  const Eigen::Vector2d folded = camera.ImgFromCam(outside.point_in_world.cast<double>());
  ASSERT_TRUE(folded.x() >= 0 && folded.x() < 320);  // the fold is real
  const SparsePrior prior = MapReprojector(map).Reproject(camera, Rigid3d());
  EXPECT_EQ(cv::countNonZero(prior.depth), 0);
}

TEST(PriorReproject, DepthRangeAndBehindCamera) {
  const Camera camera = Camera::Pinhole(64, 48, 50, 50, 32, 24);
  MapBundle map;
  for (float z : {-2.f, 0.05f, 60.f}) {
    MapPoint p;
    p.point_in_world = Eigen::Vector3f(0, 0, z);
    map.points.push_back(p);
  }
  EXPECT_EQ(cv::countNonZero(MapReprojector(map).Reproject(camera, Rigid3d()).depth), 0);
}

TEST(PriorReproject, DensePointsMarkedAndOptional) {
  const Camera camera = Camera::Pinhole(64, 48, 50, 50, 32, 24);
  MapBundle map;
  DensePoint d;
  d.point_in_world = Eigen::Vector3f(0, 0, 2);
  d.normal = Eigen::Vector3f(0, 0, -1);
  d.color << 1, 2, 3;
  map.dense.push_back(d);
  const MapReprojector reprojector(map);
  SparsePrior prior = reprojector.Reproject(camera, Rigid3d());
  EXPECT_EQ(prior.point_id.at<int>(24, 32), -2);
  ReprojectOptions options;
  options.use_dense = false;
  prior = reprojector.Reproject(camera, Rigid3d(), options);
  EXPECT_EQ(cv::countNonZero(prior.depth), 0);
}

TEST(PriorReproject, InvalidOptionsThrow) {
  ReprojectOptions options;
  options.min_depth = 5;
  options.max_depth = 1;
  std::string why;
  EXPECT_FALSE(options.Check(&why));
  EXPECT_FALSE(why.empty());
  EXPECT_THROW(MapReprojector(MapBundle()).Reproject(Camera::Pinhole(8, 8, 5, 5, 4, 4), Rigid3d(), options),
               std::exception);
}

// ---- Visibility from the map's observations (internal::MapVisibility) ----

// A camera at `center` (query camera frame = world, y down) looking along `direction`.
Rigid3d LookFrom(const Eigen::Vector3d& center, const Eigen::Vector3d& direction) {
  const Eigen::Vector3d z = direction.normalized();
  const Eigen::Vector3d x = Eigen::Vector3d::UnitY().cross(z).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d R;
  R << x.transpose(), y.transpose(), z.transpose();
  return Rigid3d::FromMatrix(R, -R * center);
}

const Camera& TestCamera() {
  static const Camera camera = Camera::Pinhole(320, 240, 250, 250, 159.5, 119.5);
  return camera;
}

// Appends a grid of points on the plane z = depth (world), x in [x0, x1], y in
// [y0, y1], every `step` metres; returns their indices.
std::vector<int> AddGridZ(MapBundle* map, double depth, double x0, double x1, double y0, double y1, double step) {
  std::vector<int> ids;
  for (double x = x0; x <= x1 + 1e-9; x += step)
    for (double y = y0; y <= y1 + 1e-9; y += step) {
      MapPoint p;
      p.point_in_world = Eigen::Vector3f(x, y, depth);
      ids.push_back(static_cast<int>(map->points.size()));
      map->points.push_back(p);
    }
  return ids;
}

// A database image of TestCamera at `cam_from_world` that observed `ids`: its
// keypoints are their projections (points outside its image are skipped).
void AddObserver(MapBundle* map, const Rigid3d& cam_from_world, const std::vector<int>& ids) {
  const Camera& camera = TestCamera();
  map->cameras["cam"] = camera;
  MapImage image;
  image.name = "db" + std::to_string(map->images.size()) + ".png";
  image.camera_id = "cam";
  image.cam_from_world = cam_from_world;
  for (int id : ids) {
    const Eigen::Vector3d point_in_cam = cam_from_world * map->points[id].point_in_world.cast<double>();
    if (point_in_cam.z() <= 0) continue;
    const Eigen::Vector2d pixel = camera.ImgFromCam(point_in_cam);
    if (pixel.x() < 0 || pixel.y() < 0 || pixel.x() > camera.width - 1 || pixel.y() > camera.height - 1) continue;
    image.keypoints.emplace_back(static_cast<float>(pixel.x()), static_cast<float>(pixel.y()), 4.f);
    image.point_ids.push_back(id);
  }
  image.descriptors = cv::Mat::zeros(static_cast<int>(image.keypoints.size()), 128, CV_8U);
  map->images.push_back(image);
}

// Distinct map points among `ids` that won a pixel.
int DrawnAmong(const SparsePrior& prior, const std::vector<int>& ids) {
  std::set<int> wanted(ids.begin(), ids.end()), drawn;
  for (int v = 0; v < prior.point_id.rows; ++v)
    for (int u = 0; u < prior.point_id.cols; ++u) {
      const int id = prior.point_id.at<int>(v, u);
      if (wanted.count(id)) drawn.insert(id);
    }
  return static_cast<int>(drawn.size());
}

TEST(PriorVisibility, TangentPlanesFaceTheObservers) {
  MapBundle map;
  const std::vector<int> wall = AddGridZ(&map, 3.0, -1, 1, -1, 1, 0.1);
  MapPoint lone;
  lone.point_in_world = Eigen::Vector3f(5, 0, 3);
  map.points.push_back(lone);
  AddObserver(&map, LookFrom({0, 0, 0}, {0, 0, 1}), wall);
  AddObserver(&map, LookFrom({5, 0, 0}, {0, 0, 1}), {static_cast<int>(map.points.size()) - 1});
  const internal::MapVisibility visibility(map);
  ASSERT_EQ(visibility.num_points(), static_cast<int>(map.points.size()));
  const int centre = wall[wall.size() / 2];
  EXPECT_NEAR(visibility.normal(centre).z(), -1.0, 1e-4);  // towards the observer at z = 0
  EXPECT_NEAR(visibility.spacing(centre), 0.1, 1e-4);     // 4 grid neighbours at one step
  EXPECT_FALSE(visibility.seen_through(centre));
  EXPECT_EQ(visibility.normal(static_cast<int>(map.points.size()) - 1).norm(), 0.f);  // alone: no plane
}

TEST(PriorVisibility, BackOfAWallObservedFromTheOtherSideIsDropped) {
  // The query at the origin looks at a wall at z = 4 whose points were observed
  // only from z = 8, i.e. from behind: the query sees the wall's other face.
  MapBundle map;
  const std::vector<int> wall = AddGridZ(&map, 4.0, -1, 1, -0.6, 0.6, 0.1);
  AddObserver(&map, LookFrom({0, 0, 8}, {0, 0, -1}), wall);
  const MapReprojector reprojector(map);
  const SparsePrior prior = reprojector.Reproject(TestCamera(), Rigid3d());
  EXPECT_EQ(DrawnAmong(prior, wall), 0);
  EXPECT_EQ(cv::countNonZero(prior.depth), 0);

  ReprojectOptions no_visibility;
  no_visibility.test_visibility = false;
  EXPECT_GT(DrawnAmong(reprojector.Reproject(TestCamera(), Rigid3d(), no_visibility), wall), 200);

  // Observed from the query's side (0.5 m beside it): every point is kept.
  MapBundle seen_from_front = map;
  seen_from_front.images.clear();
  AddObserver(&seen_from_front, LookFrom({0.5, 0, 0}, {0, 0, 1}), wall);
  EXPECT_EQ(DrawnAmong(MapReprojector(seen_from_front).Reproject(TestCamera(), Rigid3d()), wall),
            static_cast<int>(wall.size()));
}

TEST(PriorVisibility, PointWithoutTangentPlaneNeedsAnObserverNearTheQueryDirection) {
  // One point 4 m ahead; the angle at the point between the rays to the query
  // (origin) and to the observer decides.
  auto drawn_when_observed_from = [](const Eigen::Vector3d& observer) {
    MapBundle map;
    MapPoint p;
    p.point_in_world = Eigen::Vector3f(0, 0, 4);
    map.points.push_back(p);
    AddObserver(&map, LookFrom(observer, Eigen::Vector3d(0, 0, 4) - observer), {0});
    return DrawnAmong(MapReprojector(map).Reproject(TestCamera(), Rigid3d()), {0});
  };
  EXPECT_EQ(drawn_when_observed_from({1.5, 0, 0}), 1);   // 20.6 degrees
  EXPECT_EQ(drawn_when_observed_from({4.0, 0, 1.0}), 1);  // 53.1 degrees
  EXPECT_EQ(drawn_when_observed_from({4.0, 0, 4.0}), 0);  // 90 degrees
  EXPECT_EQ(drawn_when_observed_from({0, 0, 8}), 0);      // 180 degrees: from behind
}

TEST(PriorVisibility, QueryFarBeyondItsObserversIsDropped) {
  // Point 10 m ahead on the optical axis, observed from straight in front of it.
  auto drawn_when_observer_at = [](double observer_z) {
    MapBundle map;
    MapPoint p;
    p.point_in_world = Eigen::Vector3f(0, 0, 10);
    map.points.push_back(p);
    AddObserver(&map, LookFrom({0, 0, observer_z}, {0, 0, 1}), {0});
    return DrawnAmong(MapReprojector(map).Reproject(TestCamera(), Rigid3d()), {0});
  };
  EXPECT_EQ(drawn_when_observer_at(5.0), 1);  // observer 5 m away: 10 <= 3 x 5
  EXPECT_EQ(drawn_when_observer_at(7.0), 0);  // 3 m away: 10 > 3 x 3
}

TEST(PriorVisibility, HiddenBackFacesStillOcclude) {
  // A pillar face at z = 3 seen only from behind (x in [-0.5, 0.5]) in front of a
  // wall at z = 6 seen from the query's side. The wall behind the pillar is hidden
  // by the pillar's back face, the rest of the wall is drawn, the back face is not.
  MapBundle map;
  const std::vector<int> back = AddGridZ(&map, 3.0, -0.5, 0.5, -0.8, 0.8, 0.1);
  const std::vector<int> wall = AddGridZ(&map, 6.0, -3.5, 3.5, -2.0, 2.0, 0.1);
  AddObserver(&map, LookFrom({0, 0, 7}, {0, 0, -1}), back);
  AddObserver(&map, LookFrom({0, 0, 0}, {0, 0, 1}), wall);
  const SparsePrior prior = MapReprojector(map).Reproject(TestCamera(), Rigid3d());
  EXPECT_EQ(DrawnAmong(prior, back), 0);
  int behind = 0, beside = 0;
  for (int v = 0; v < prior.depth.rows; ++v)
    for (int u = 0; u < prior.depth.cols; ++u) {
      const float d = prior.depth.at<float>(v, u);
      if (d == 0) continue;
      EXPECT_NEAR(d, 6.0, 1e-4);
      const Eigen::Vector3d ray = TestCamera().CamFromImg(Eigen::Vector2d(u, v));
      // The pillar face spans |x| <= 0.5, |y| <= 0.8 at z = 3.
      if (std::abs(ray.x() * 3) < 0.45 && std::abs(ray.y() * 3) < 0.75) ++behind;
      if (std::abs(ray.x() * 3) > 0.8) ++beside;
    }
  EXPECT_EQ(behind, 0);
  EXPECT_GT(beside, 1000);
}

TEST(PriorVisibility, SparselySampledWallHidesTheBackgroundInItsGaps) {
  // A wall at z = 2 sampled every 0.2 m (25 px at f = 250) in front of a
  // background at z = 5 sampled every 0.05 m, both observed from the query.
  MapBundle map;
  const std::vector<int> wall = AddGridZ(&map, 2.0, -0.6, 0.6, -0.4, 0.4, 0.2);
  const std::vector<int> background = AddGridZ(&map, 5.0, -3.0, 3.0, -2.4, 2.4, 0.05);
  AddObserver(&map, LookFrom({0, 0, 0}, {0, 0, 1}), wall);
  AddObserver(&map, LookFrom({0.2, 0, 0}, {0, 0, 1}), background);
  auto background_inside_wall = [&](const SparsePrior& prior) {
    int count = 0;
    for (int v = 0; v < prior.depth.rows; ++v)
      for (int u = 0; u < prior.depth.cols; ++u) {
        if (prior.depth.at<float>(v, u) < 4.0f) continue;
        const Eigen::Vector3d ray = TestCamera().CamFromImg(Eigen::Vector2d(u, v));
        if (std::abs(ray.x() * 2) < 0.55 && std::abs(ray.y() * 2) < 0.35) ++count;
      }
    return count;
  };
  ReprojectOptions options;
  options.occlusion_footprint = 0.03;  // square footprints alone leave the gaps open
  options.disc_spacing_factor = 0;
  const MapReprojector reprojector(map);
  EXPECT_GT(background_inside_wall(reprojector.Reproject(TestCamera(), Rigid3d(), options)), 500);
  options.disc_spacing_factor = 2.5;  // discs of 2.5 x 0.2 m close them
  const SparsePrior prior = reprojector.Reproject(TestCamera(), Rigid3d(), options);
  EXPECT_EQ(background_inside_wall(prior), 0);
  EXPECT_EQ(DrawnAmong(prior, wall), static_cast<int>(wall.size()));
  EXPECT_GT(DrawnAmong(prior, background), 3000);  // around the wall
}

TEST(PriorVisibility, FloorAtAGrazingAngleKeepsItsFartherPoints) {
  // Floor 1.5 m below the camera (y = 1.5, y down) from 2 to 5 m ahead, every 0.1 m:
  // rows 2.3 px apart at 5 m. A square footprint of 0.3 m covers farther floor
  // points (more than 10 % deeper) in the rows above; a disc in the floor does not.
  MapBundle map;
  std::vector<int> floor;
  for (double z = 2.0; z <= 5.0 + 1e-9; z += 0.1)
    for (double x = -1.0; x <= 1.0 + 1e-9; x += 0.1) {
      MapPoint p;
      p.point_in_world = Eigen::Vector3f(x, 1.5, z);
      floor.push_back(static_cast<int>(map.points.size()));
      map.points.push_back(p);
    }
  AddObserver(&map, LookFrom({0, 0, 0}, {0, 0.4, 1}), floor);
  ASSERT_EQ(map.images[0].point_ids.size(), floor.size());  // the observer saw all of it
  int in_view = 0;  // the query looks straight ahead: the floor from 3.2 m on
  for (int id : floor) {
    const Eigen::Vector2d pixel = TestCamera().ImgFromCam(map.points[id].point_in_world.cast<double>());
    in_view += std::lround(pixel.y()) < TestCamera().height && std::lround(pixel.x()) >= 0 &&
               std::lround(pixel.x()) < TestCamera().width;
  }
  ASSERT_GT(in_view, 200);
  ReprojectOptions options;
  options.splat_radius = 0;
  options.occlusion_footprint = 0.3;
  const MapReprojector reprojector(map);
  const int with_discs = DrawnAmong(reprojector.Reproject(TestCamera(), Rigid3d(), options), floor);
  options.disc_spacing_factor = 0;
  const int with_squares = DrawnAmong(reprojector.Reproject(TestCamera(), Rigid3d(), options), floor);
  EXPECT_EQ(with_discs, in_view);
  EXPECT_LT(with_squares, 0.8 * in_view);
}

TEST(PriorVisibility, PointsDatabaseImagesSawThroughAreNotSolid) {
  // A wall at z = 5 observed by three database images; a patch at z = 3 (someone
  // standing there during one recording) observed by the first only. The other two
  // saw the wall through the patch: it is neither drawn nor an occluder.
  MapBundle map;
  const std::vector<int> wall = AddGridZ(&map, 5.0, -2.5, 2.5, -1.8, 1.8, 0.04);
  const std::vector<int> ghost = AddGridZ(&map, 3.0, -0.3, 0.3, -0.3, 0.3, 0.1);
  std::vector<int> first = wall;
  first.insert(first.end(), ghost.begin(), ghost.end());
  AddObserver(&map, LookFrom({0.1, 0, 0}, {0, 0, 1}), first);
  AddObserver(&map, LookFrom({-0.1, 0, 0}, {0, 0, 1}), wall);
  AddObserver(&map, LookFrom({0, 0.1, 0}, {0, 0, 1}), wall);
  const internal::MapVisibility visibility(map);
  for (int id : ghost) EXPECT_TRUE(visibility.seen_through(id)) << id;
  int wall_seen_through = 0;
  for (int id : wall) wall_seen_through += visibility.seen_through(id);
  EXPECT_EQ(wall_seen_through, 0);

  const SparsePrior prior = MapReprojector(map).Reproject(TestCamera(), Rigid3d());
  EXPECT_EQ(DrawnAmong(prior, ghost), 0);
  // The wall behind the patch (|x|, |y| <= 0.5 at z = 5) is drawn.
  int behind = 0;
  for (int id : wall) {
    const Eigen::Vector3f& p = map.points[id].point_in_world;
    if (std::abs(p.x()) < 0.45f && std::abs(p.y()) < 0.45f) behind += DrawnAmong(prior, {id});
  }
  EXPECT_GT(behind, 400);
}

// A wall 4 m ahead of the origin with one database image at `observer_center`
// looking along `observer_direction` that observed all of it.
MapBundle WallObservedFrom(const Eigen::Vector3d& observer_center, const Eigen::Vector3d& observer_direction,
                           std::vector<int>* wall) {
  MapBundle map;
  *wall = AddGridZ(&map, 4.0, -1, 1, -0.6, 0.6, 0.1);
  AddObserver(&map, LookFrom(observer_center, observer_direction), *wall);
  return map;
}

TEST(MapReprojector, EachMapOwnsItsDerivedData) {
  // The same wall points in two maps, observed from behind in one and from the
  // query's side in the other: held at once and queried in turn, each reprojector
  // answers with its own map's visibility (nothing is shared through the process).
  std::vector<int> wall;
  const MapBundle behind = WallObservedFrom({0, 0, 8}, {0, 0, -1}, &wall);
  const MapBundle in_front = WallObservedFrom({0, 0, 0}, {0, 0, 1}, &wall);
  ASSERT_EQ(behind.points.size(), in_front.points.size());
  const MapReprojector from_behind(behind), from_front(in_front);
  EXPECT_TRUE(from_behind.has_visibility());
  EXPECT_EQ(&from_behind.map(), &behind);
  const int all = static_cast<int>(wall.size());
  for (int round = 0; round < 2; ++round) {
    EXPECT_EQ(DrawnAmong(from_behind.Reproject(TestCamera(), Rigid3d()), wall), 0) << round;
    EXPECT_EQ(DrawnAmong(from_front.Reproject(TestCamera(), Rigid3d()), wall), all) << round;
  }
  // A map changed in place (its observer moved to the query's side, keypoints
  // following) and prepared again gives the new answer; the old reprojector of the
  // other map is unaffected.
  MapBundle moved = behind;
  const MapReprojector before_move(moved);
  EXPECT_EQ(DrawnAmong(before_move.Reproject(TestCamera(), Rigid3d()), wall), 0);
  moved.images[0] = in_front.images[0];
  EXPECT_EQ(DrawnAmong(MapReprojector(moved).Reproject(TestCamera(), Rigid3d()), wall), all);
  EXPECT_EQ(DrawnAmong(from_behind.Reproject(TestCamera(), Rigid3d()), wall), 0);

  // Two reprojectors of one map give the same bytes.
  const SparsePrior once = from_front.Reproject(TestCamera(), LookFrom({0.2, 0.1, 0.5}, {0.1, 0, 1}));
  const SparsePrior twice = MapReprojector(in_front).Reproject(TestCamera(), LookFrom({0.2, 0.1, 0.5}, {0.1, 0, 1}));
  EXPECT_GT(cv::countNonZero(once.depth), 1000);
  EXPECT_EQ(cv::countNonZero(once.depth != twice.depth), 0);
  EXPECT_EQ(cv::countNonZero(once.point_id != twice.point_id), 0);
}

TEST(MapReprojector, MapWithoutDatabaseImagesHasNoVisibilityModel) {
  // Nothing observed the wall, so nothing says where it can be seen from: drawn
  // from behind too, with or without the visibility test.
  std::vector<int> wall;
  MapBundle map = WallObservedFrom({0, 0, 8}, {0, 0, -1}, &wall);
  map.images.clear();
  const MapReprojector reprojector(map);
  EXPECT_FALSE(reprojector.has_visibility());
  ReprojectOptions no_visibility;
  no_visibility.test_visibility = false;
  EXPECT_EQ(DrawnAmong(reprojector.Reproject(TestCamera(), Rigid3d()), wall),
            DrawnAmong(reprojector.Reproject(TestCamera(), Rigid3d(), no_visibility), wall));
  EXPECT_GT(DrawnAmong(reprojector.Reproject(TestCamera(), Rigid3d()), wall), 200);
}

// Appends a grid of dense points on the plane z = depth (world), observed by the
// map images `views`; returns their indices into map->dense.
std::vector<int> AddDenseGridZ(MapBundle* map, double depth, double x0, double x1, double y0, double y1,
                               double step, const std::vector<uint32_t>& views) {
  std::vector<int> ids;
  for (double x = x0; x <= x1 + 1e-9; x += step)
    for (double y = y0; y <= y1 + 1e-9; y += step) {
      DensePoint p;
      p.point_in_world = Eigen::Vector3f(x, y, depth);
      p.normal = Eigen::Vector3f(0, 0, -1);
      p.color << 10, 20, 30;
      p.views = views;
      ids.push_back(static_cast<int>(map->dense.size()));
      map->dense.push_back(p);
    }
  return ids;
}

TEST(PriorVisibility, DenseBackOfAWallObservedFromTheOtherSideIsDropped) {
  // An MVS wall at z = 4 whose depth maps all looked from z = 8: from the origin
  // the query sees the wall's other face, which no view saw.
  MapBundle map;
  AddObserver(&map, LookFrom({0, 0, 8}, {0, 0, -1}), {});
  AddDenseGridZ(&map, 4.0, -1, 1, -0.6, 0.6, 0.02, {0});
  const internal::MapVisibility visibility(map);
  ASSERT_EQ(visibility.num_points(), static_cast<int>(map.dense.size()));
  EXPECT_NEAR(visibility.normal(static_cast<int>(map.dense.size()) / 2).z(), 1.0, 1e-4);  // towards z = 8
  EXPECT_EQ(cv::countNonZero(MapReprojector(map).Reproject(TestCamera(), Rigid3d()).depth), 0);

  // Dense points without observing images (sensor depth fusion) are drawn as before.
  MapBundle unobserved = map;
  for (DensePoint& p : unobserved.dense) p.views.clear();
  EXPECT_GT(cv::countNonZero(MapReprojector(unobserved).Reproject(TestCamera(), Rigid3d()).depth),
            8000);  // ~125 x 75 px

  // Seen from behind the observers, the same wall is drawn. (The free-space test
  // withholds some of its edge: from 1 m behind the one view, the rays to the
  // wall's rim run outside and back into the cone that view carved, a known
  // limitation of the test, docs/mapping.md "A free-space test at query time".)
  const Rigid3d behind = LookFrom({0, 0, 9}, {0, 0, -1});
  ReprojectOptions no_free_space;
  no_free_space.test_free_space = false;
  EXPECT_GT(cv::countNonZero(MapReprojector(map).Reproject(TestCamera(), behind, no_free_space).depth),
            4000);  // ~100 x 60 px
  ReprojectOptions free_space;
  free_space.test_free_space = true;
  EXPECT_GT(cv::countNonZero(MapReprojector(map).Reproject(TestCamera(), behind, free_space).depth), 3000);
}

TEST(PriorVisibility, DensePointTheViewsLookedThroughIsDropped) {
  // Two views at z = 0 saw a dense wall at z = 4 through where a dense point floats
  // at z = 2 (seen by a third view from the side): it is not solid.
  MapBundle map;
  AddObserver(&map, LookFrom({0, 0, 0}, {0, 0, 1}), {});
  AddObserver(&map, LookFrom({0.3, 0, 0}, {0, 0, 1}), {});
  AddObserver(&map, LookFrom({-2, 0, 2}, {1, 0, 0}), {});
  AddDenseGridZ(&map, 4.0, -1.5, 1.5, -1, 1, 0.05, {0, 1});
  DensePoint floating;
  floating.point_in_world = Eigen::Vector3f(0, 0, 2);
  floating.normal = Eigen::Vector3f(-1, 0, 0);
  floating.color << 1, 2, 3;
  floating.views = {2};
  map.dense.push_back(floating);
  const int floating_id = static_cast<int>(map.dense.size()) - 1;
  const internal::MapVisibility visibility(map);
  ASSERT_EQ(visibility.num_points(), static_cast<int>(map.dense.size()));
  EXPECT_TRUE(visibility.seen_through(floating_id));
  EXPECT_FALSE(visibility.seen_through(0));
  ReprojectOptions options;
  options.splat_radius = 0;
  EXPECT_NEAR(MapReprojector(map).Reproject(TestCamera(), Rigid3d(), options).depth.at<float>(120, 160), 4.0, 1e-3);

  // Without its observers nothing says it is not solid: it wins its pixel.
  map.dense[floating_id].views.clear();
  EXPECT_NEAR(MapReprojector(map).Reproject(TestCamera(), Rigid3d(), options).depth.at<float>(120, 160), 2.0, 1e-3);
}

TEST(MapReprojector, MapChangedSinceItWasPreparedIsRefused) {
  std::vector<int> wall;
  MapBundle map = WallObservedFrom({0, 0, 0}, {0, 0, 1}, &wall);
  const MapReprojector reprojector(map);
  EXPECT_GT(DrawnAmong(reprojector.Reproject(TestCamera(), Rigid3d()), wall), 200);
  map.points.pop_back();
  EXPECT_THROW(reprojector.Reproject(TestCamera(), Rigid3d()), InputError);
  MapBundle with_dense = map;
  const MapReprojector dense_reprojector(with_dense);
  with_dense.dense.emplace_back();
  EXPECT_THROW(dense_reprojector.Reproject(TestCamera(), Rigid3d()), InputError);
}

TEST(PriorVisibility, DistanceRatioBelowOneIsRefused) {
  ReprojectOptions options;
  options.max_distance_ratio = 0.5;
  std::string why;
  EXPECT_FALSE(options.Check(&why));
  EXPECT_FALSE(why.empty());
  std::vector<int> wall;
  const MapBundle map = WallObservedFrom({0, 0, 0}, {0, 0, 1}, &wall);
  EXPECT_THROW(MapReprojector(map).Reproject(TestCamera(), Rigid3d(), options), InputError);
}

}  // namespace
}  // namespace dnd
