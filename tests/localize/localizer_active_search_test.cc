// localize/active_search.h: pose-guided 2D-3D matching on a hand-made map whose
// points project to known pixels, with descriptors chosen so the answer is known.
#include "localize/active_search.h"

#include <random>

#include <gtest/gtest.h>

namespace dnd {
namespace {

struct SearchScene {
  Camera camera = Camera::Pinhole(320, 240, 250, 250, 160, 120);
  Rigid3d gt;  // the query's cam_from_world (identity: the map image's pose)
  MapBundle map;
  std::vector<DatabaseImageIndex> database;
  Features query;
  cv::Mat query_float;
  std::vector<int> no_words;

  // n points on a 10 x n/10 grid at 4 m; descriptor i is a random unit vector;
  // query keypoint i sits 1 px from point i's projection with point i's descriptor.
  explicit SearchScene(int n) {
    std::mt19937_64 rng(7);
    std::normal_distribution<float> g(0.f, 1.f);
    MapImage image;
    image.name = "db";
    image.cam_from_world = gt;
    cv::Mat descriptors(n, 128, CV_32F);
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector2d pixel(20.0 + 28.0 * (i % 10), 20.0 + 40.0 * (i / 10));
      MapPoint p;
      p.point_in_world = (camera.CamFromImg(pixel) * 4.0).cast<float>();
      map.points.push_back(p);
      image.point_ids.push_back(i);
      for (int d = 0; d < 128; ++d) descriptors.at<float>(i, d) = std::abs(g(rng));
      cv::normalize(descriptors.row(i), descriptors.row(i));
      query.keypoints.emplace_back(cv::Point2f(static_cast<float>(pixel.x() + 1), static_cast<float>(pixel.y())), 2.f);
    }
    map.images.push_back(image);
    DatabaseImageIndex entry;
    entry.point_ids = image.point_ids;
    entry.index = DescriptorIndex::ForDatabase(descriptors, MatchingOptions{});
    database.push_back(std::move(entry));
    query_float = descriptors.clone();
  }
  ActiveSearchQuery Query() const { return {&query, &query_float, &no_words, &camera}; }
};

TEST(LocaliserActiveSearch, MatchesEachKeypointToThePointProjectedBesideIt) {
  const SearchScene scene(40);
  const ActiveSearch search(scene.map, scene.database, ActiveSearchOptions{}, false);
  std::vector<Eigen::Vector2d> pixels;
  std::vector<Eigen::Vector3d> points;
  search.Match(scene.Query(), scene.gt, {0}, 5.0, &pixels, &points);
  ASSERT_EQ(pixels.size(), 40u);
  ASSERT_EQ(points.size(), 40u);
  for (size_t i = 0; i < pixels.size(); ++i) {
    // In map-point order, each with its own keypoint.
    EXPECT_EQ(points[i], scene.map.points[i].point_in_world.cast<double>()) << i;
    EXPECT_EQ(pixels[i], Eigen::Vector2d(scene.query.keypoints[i].pt.x, scene.query.keypoints[i].pt.y)) << i;
  }
}

TEST(LocaliserActiveSearch, NothingBeyondTheRadiusOrOutsideTheImage) {
  const SearchScene scene(40);
  const ActiveSearch search(scene.map, scene.database, ActiveSearchOptions{}, true);
  std::vector<Eigen::Vector2d> pixels;
  std::vector<Eigen::Vector3d> points;
  // The keypoints are 1 px from the projections: a 0.5 px window finds none.
  search.Match(scene.Query(), scene.gt, {0}, 0.5, &pixels, &points);
  EXPECT_TRUE(pixels.empty());
  // Turned 180 degrees, the points are behind the camera.
  Rigid3d away = scene.gt;
  away.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY()));
  search.Match(scene.Query(), away, {0}, 5.0, &pixels, &points);
  EXPECT_TRUE(pixels.empty());
  // Not retrieved and farther than max_distance_m: the image's points are not searched.
  ActiveSearchOptions near_only;
  near_only.max_distance_m = 1.0;
  const ActiveSearch bounded(scene.map, scene.database, near_only, false);
  Rigid3d far = scene.gt;
  far.translation = Eigen::Vector3d(0, 0, -2.0);  // 2 m behind the map image, looking the same way
  bounded.Match(scene.Query(), far, {}, 50.0, &pixels, &points);
  EXPECT_TRUE(pixels.empty());
  bounded.Match(scene.Query(), far, {0}, 50.0, &pixels, &points);
  EXPECT_FALSE(pixels.empty());
}

TEST(LocaliserActiveSearch, AKeypointMeetsOnlyPointsThatShareOneOfItsWords) {
  SearchScene scene(40);
  // Keypoint i's two nearest words are i and 100 + i; point i's observation has
  // word i, except point 7 (107: the keypoint's second word) and point 5 (261,
  // which a 256-bit word set cannot tell from 5).
  std::vector<int> words;
  for (int i = 0; i < 40; ++i) words.insert(words.end(), {i, 100 + i});
  scene.database[0].words.resize(40);
  for (int i = 0; i < 40; ++i) scene.database[0].words[i] = i;
  scene.database[0].words[7] = 107;
  scene.database[0].words[5] = 261;
  const ActiveSearch search(scene.map, scene.database, ActiveSearchOptions{}, false);
  std::vector<Eigen::Vector2d> pixels;
  std::vector<Eigen::Vector3d> points;
  search.Match({&scene.query, &scene.query_float, &words, &scene.camera}, scene.gt, {0}, 5.0, &pixels, &points);
  ASSERT_EQ(points.size(), 39u);
  for (const Eigen::Vector3d& p : points) EXPECT_NE(p, scene.map.points[5].point_in_world.cast<double>());
  EXPECT_EQ(points[6], scene.map.points[7].point_in_world.cast<double>());  // map-point order, 5 left out
  // Without the word filter (no query words) point 5 is found again.
  search.Match(scene.Query(), scene.gt, {0}, 5.0, &pixels, &points);
  EXPECT_EQ(points.size(), 39u + 40u);
}

TEST(LocaliserActiveSearch, OptionsCheckNamesTheField) {
  ActiveSearchOptions o;
  std::string why;
  EXPECT_TRUE(o.Check(&why));
  o.radius_deg = 50;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_EQ(why, "active_search.radius_deg must be in (0, 45)");
}

}  // namespace
}  // namespace dnd
