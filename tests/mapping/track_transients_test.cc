// The SfM track test (mapping/track_transients.h) on a hand-made map: five cameras
// in a row look at a textured wall 5 m away with a box face in front of it; each
// observes the points it can see at their exact projections. A ghost in front of the
// wall (a person matched in two frames), a point behind the wall and the static
// points are put to the vote.
#include <gtest/gtest.h>

#include "core/error.h"
#include "mapping/track_transients.h"

namespace dnd {
namespace {

constexpr double kWallZ = 5.0, kBoxZ = 3.0, kBoxHalf = 0.2;  // the box face: |x|, |y| <= kBoxHalf

struct HandMadeMap {
  MapBundle map;
  int ghost = -1, behind = -1, box_point = -1, wall_point = -1;
};

// Whether the segment from `centre` to `point` passes through the box face.
bool HiddenByBox(const Eigen::Vector3d& centre, const Eigen::Vector3d& point) {
  if (point.z() <= kBoxZ + 1e-9) return false;
  const double s = (kBoxZ - centre.z()) / (point.z() - centre.z());
  const Eigen::Vector3d hit = centre + s * (point - centre);
  return std::abs(hit.x()) <= kBoxHalf && std::abs(hit.y()) <= kBoxHalf;
}

// `observed_by[k]`: the cameras that observe point k (empty = all that see it).
HandMadeMap MakeMap(const std::vector<Eigen::Vector3d>& extra, const std::vector<std::vector<int>>& extra_observers) {
  HandMadeMap h;
  MapBundle& map = h.map;
  map.cameras["cam"] = Camera::Pinhole(320, 240, 250, 250, 159.5, 119.5);
  std::vector<Eigen::Vector3d> points;
  for (double x = -2.0; x <= 2.0 + 1e-9; x += 0.1)
    for (double y = -1.5; y <= 1.5 + 1e-9; y += 0.1) points.push_back({x, y, kWallZ});
  h.wall_point = static_cast<int>(points.size() / 2);
  for (double x = -kBoxHalf; x <= kBoxHalf + 1e-9; x += 0.05)
    for (double y = -kBoxHalf; y <= kBoxHalf + 1e-9; y += 0.05) points.push_back({x, y, kBoxZ});
  h.box_point = static_cast<int>(points.size()) - 3;
  const int num_static = static_cast<int>(points.size());
  for (const Eigen::Vector3d& p : extra) points.push_back(p);
  for (const Eigen::Vector3d& p : points) {
    MapPoint mp;
    mp.point_in_world = p.cast<float>();
    map.points.push_back(mp);
  }
  for (int c = 0; c < 5; ++c) {
    MapImage image;
    image.name = "cam" + std::to_string(c);
    image.camera_id = "cam";
    const Eigen::Vector3d centre(-1.0 + 0.5 * c, 0.0, 0.0);
    image.cam_from_world = Rigid3d(Eigen::Quaterniond::Identity(), -centre);  // looks along +z
    for (size_t k = 0; k < points.size(); ++k) {
      const int extra_index = static_cast<int>(k) - num_static;
      if (extra_index >= 0) {
        const std::vector<int>& who = extra_observers[extra_index];
        if (std::find(who.begin(), who.end(), c) == who.end()) continue;
      } else if (HiddenByBox(centre, points[k])) {
        continue;
      }
      const Eigen::Vector2d px = map.cameras["cam"].ImgFromCam(image.cam_from_world * points[k]);
      if (px.x() < 0 || px.y() < 0 || px.x() > 319 || px.y() > 239) continue;
      image.keypoints.emplace_back(static_cast<float>(px.x()), static_cast<float>(px.y()), 2.f);
      image.point_ids.push_back(static_cast<int32_t>(k));
    }
    image.descriptors = cv::Mat::zeros(static_cast<int>(image.keypoints.size()), 128, CV_8U);
    map.images.push_back(std::move(image));
  }
  for (MapPoint& p : map.points) p.track_length = 0;
  for (const MapImage& image : map.images)
    for (int32_t id : image.point_ids) ++map.points[id].track_length;
  if (!extra.empty()) {
    h.ghost = num_static;
    if (extra.size() > 1) h.behind = num_static + 1;
  }
  return h;
}

TEST(TrackTransients, GhostSeenThroughIsRemovedStaticPointsStay) {
  // The ghost: 2 m away, seen by the two leftmost cameras (one moment of the run);
  // the other three look through its position at the wall. Behind the wall: a bad
  // match at 7 m that both its observers see the wall in front of.
  const HandMadeMap h = MakeMap({{-0.3, 0.1, 2.0}, {0.6, -0.4, 7.0}}, {{0, 1}, {3, 4}});
  const TrackTransientOptions options;
  const TrackTransientResult result = FindTransientTracks(h.map, options);
  ASSERT_EQ(result.votes.size(), h.map.points.size());
  const TrackVotes& ghost = result.votes[h.ghost];
  EXPECT_EQ(ghost.observers, 2);
  EXPECT_GE(ghost.seen_through, 2) << "the cameras that looked through it at the wall";
  EXPECT_EQ(ghost.floating, 2) << "its observers see the wall all around it";
  EXPECT_TRUE(result.transient[h.ghost]);
  EXPECT_EQ(result.votes[h.behind].buried, 2);
  EXPECT_TRUE(result.transient[h.behind]);
  // The wall and the box face in front of it: observed with neighbours at their
  // depth; the box is nearer than the wall, never seen through.
  EXPECT_FALSE(result.transient[h.wall_point]);
  EXPECT_FALSE(result.transient[h.box_point]);
  EXPECT_EQ(result.votes[h.box_point].seen_through, 0);
  EXPECT_EQ(result.removed, 2) << result.Summary();
}

TEST(TrackTransients, OneDissentingViewDoesNotRemoveAWellObservedPoint) {
  TrackVotes votes;
  votes.observers = 4;
  votes.seen_through = 1;
  const TrackTransientOptions options;
  EXPECT_FALSE(IsTransientTrack(votes, options));  // against 1 < min_against 2
  votes.seen_through = 2;
  EXPECT_FALSE(IsTransientTrack(votes, options));  // 2 < 0.75 x 4 in favour
  votes.seen_through = 3;
  EXPECT_TRUE(IsTransientTrack(votes, options));
  votes.support = 2;  // two more views saw a surface at its depth
  EXPECT_FALSE(IsTransientTrack(votes, options));
}

TEST(TrackTransients, RemovingPointsRenumbersTheKeypoints) {
  HandMadeMap h = MakeMap({{-0.3, 0.1, 2.0}}, {{0, 1}});
  const size_t before = h.map.points.size();
  const Eigen::Vector3f last = h.map.points.back().point_in_world;
  std::vector<char> remove(before, 0);
  remove[0] = 1;
  remove[h.ghost] = 0;
  EXPECT_EQ(RemoveMapPoints(remove, &h.map), 1);
  ASSERT_EQ(h.map.points.size(), before - 1);
  EXPECT_EQ(h.map.points.back().point_in_world, last);
  for (const MapImage& image : h.map.images)
    for (size_t k = 0; k < image.point_ids.size(); ++k) {
      const int32_t id = image.point_ids[k];
      ASSERT_LT(id, static_cast<int32_t>(h.map.points.size()));
      if (id < 0) continue;
      // Each remaining keypoint still points at the point it observed.
      const Eigen::Vector3d p = image.cam_from_world * h.map.points[id].point_in_world.cast<double>();
      const Eigen::Vector2d px = h.map.cameras["cam"].ImgFromCam(p);
      EXPECT_NEAR(px.x(), image.keypoints[k].pt.x, 1e-3);
    }
  EXPECT_THROW(RemoveMapPoints(std::vector<char>(3, 0), &h.map), InputError);
}

TEST(TrackTransients, BadOptionsAndMissingCamerasThrow) {
  HandMadeMap h = MakeMap({}, {});
  TrackTransientOptions options;
  options.min_quadrants = 5;
  std::string why;
  EXPECT_FALSE(options.Check(&why));
  EXPECT_NE(why.find("min_quadrants"), std::string::npos);
  EXPECT_THROW(FindTransientTracks(h.map, options), InputError);
  h.map.images[0].camera_id = "nope";
  EXPECT_THROW(FindTransientTracks(h.map, TrackTransientOptions{}), InputError);
}

}  // namespace
}  // namespace dnd
