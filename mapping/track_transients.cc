#include "mapping/track_transients.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>

#include <fmt/format.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "core/error.h"

namespace dnd {
namespace {

// Pixels binned into square cells of `cell_px`, so that those within cell_px of a
// pixel lie in the 3x3 cells around it. Items are stored in cell order.
class PixelGrid {
 public:
  PixelGrid() = default;
  // Returns the permutation that puts `pixels` into cell order.
  std::vector<int> Build(const std::vector<Eigen::Vector2f>& pixels, const Camera& camera, double cell_px) {
    cell_px_ = cell_px;
    cells_x_ = static_cast<int>(std::ceil(camera.width / cell_px)) + 1;
    cells_y_ = static_cast<int>(std::ceil(camera.height / cell_px)) + 1;
    std::vector<int> cell_of(pixels.size());
    begin_.assign(static_cast<size_t>(cells_x_) * cells_y_ + 1, 0);
    for (size_t k = 0; k < pixels.size(); ++k) {
      const int cx = std::clamp(static_cast<int>(pixels[k].x() / cell_px), 0, cells_x_ - 1);
      const int cy = std::clamp(static_cast<int>(pixels[k].y() / cell_px), 0, cells_y_ - 1);
      cell_of[k] = cy * cells_x_ + cx;
      ++begin_[cell_of[k] + 1];
    }
    std::partial_sum(begin_.begin(), begin_.end(), begin_.begin());
    std::vector<int> order(pixels.size());
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return cell_of[a] < cell_of[b]; });
    return order;
  }
  // Calls f(slot) for the items in the 3x3 cells around `pixel` (a superset of
  // those within cell_px of it).
  template <typename F>
  void ForEachAround(const Eigen::Vector2d& pixel, F f) const {
    const int cx = static_cast<int>(pixel.x() / cell_px_), cy = static_cast<int>(pixel.y() / cell_px_);
    for (int y = std::max(0, cy - 1); y <= std::min(cells_y_ - 1, cy + 1); ++y)
      for (int x = std::max(0, cx - 1); x <= std::min(cells_x_ - 1, cx + 1); ++x)
        for (int s = begin_[y * cells_x_ + x]; s < begin_[y * cells_x_ + x + 1]; ++s) f(s);
  }

 private:
  double cell_px_ = 1.0;
  int cells_x_ = 0, cells_y_ = 0;
  std::vector<int> begin_;
};

struct ObservedPoint {
  Eigen::Vector2f pixel;
  float depth;
  int32_t id;
};

// One database image as the test reads it: the points it observed (pixel, depth),
// binned for lookups around a pixel.
struct TestView {
  const Camera* camera = nullptr;
  Rigid3d cam_from_world;
  Eigen::Vector3d centre_in_world;
  double radius_px = 4, surround_px = 16;
  PixelGrid observed_grid;
  std::vector<ObservedPoint> observed;  // in observed_grid's order
};

double ScaledPx(double value, const Camera& camera, double per_width) {
  return value > 0 ? value : std::max(2.0, camera.width * per_width);
}

TestView MakeTestView(const MapBundle& map, const MapImage& image, const TrackTransientOptions& options) {
  const auto camera_it = map.cameras.find(image.camera_id);
  if (camera_it == map.cameras.end())
    throw InputError(fmt::format("transient tracks: image {} has camera '{}', which the map does not hold", image.name,
                                 image.camera_id));
  if (image.point_ids.size() != image.keypoints.size())
    throw InputError(fmt::format("transient tracks: image {} has {} keypoints and {} point ids", image.name,
                                 image.keypoints.size(), image.point_ids.size()));
  TestView view;
  view.camera = &camera_it->second;
  view.cam_from_world = image.cam_from_world;
  view.centre_in_world = CameraCenterInWorld(image.cam_from_world);
  view.radius_px = ScaledPx(options.radius_px, *view.camera, 1.0 / 80);
  view.surround_px = std::max(view.radius_px, ScaledPx(options.surround_px, *view.camera, 1.0 / 12));

  std::vector<ObservedPoint> observed;
  for (size_t k = 0; k < image.keypoints.size(); ++k) {
    const Eigen::Vector2f pixel(image.keypoints[k].pt.x, image.keypoints[k].pt.y);
    const int32_t id = image.point_ids[k];
    if (id < 0 || id >= static_cast<int32_t>(map.points.size())) continue;
    const double z = (image.cam_from_world * map.points[id].point_in_world.cast<double>()).z();
    if (z > 0) observed.push_back({pixel, static_cast<float>(z), id});
  }
  std::vector<Eigen::Vector2f> observed_pixels;
  for (const ObservedPoint& o : observed) observed_pixels.push_back(o.pixel);
  for (int k : view.observed_grid.Build(observed_pixels, *view.camera, view.surround_px))
    view.observed.push_back(observed[k]);
  return view;
}

// Projects `point_in_world` into `view`; false when it falls behind the camera or
// outside the image.
bool Project(const TestView& view, const Eigen::Vector3d& point_in_world, Eigen::Vector2d* pixel, double* z) {
  const Eigen::Vector3d point_in_cam = view.cam_from_world * point_in_world;
  *z = point_in_cam.z();
  if (!(point_in_cam.z() > 1e-3)) return false;
  const Camera& camera = *view.camera;
  // A pinhole bound first: distortion models fold back far outside the field of view.
  const double w = camera.width, h = camera.height, margin = 0.25;
  const double u0 = camera.FocalX() * point_in_cam.x() / point_in_cam.z() + camera.PrincipalX();
  const double v0 = camera.FocalY() * point_in_cam.y() / point_in_cam.z() + camera.PrincipalY();
  if (u0 < -margin * w || u0 > (1 + margin) * w || v0 < -margin * h || v0 > (1 + margin) * h) return false;
  *pixel = camera.ImgFromCam(point_in_cam);
  return pixel->allFinite() && pixel->x() >= -0.5 && pixel->y() >= -0.5 && pixel->x() < w - 0.5 && pixel->y() < h - 0.5;
}

// What a view's observed points say about depth z at `pixel`: those within
// radius_px, and per quadrant around it, those within surround_px.
struct Surroundings {
  int near_count = 0;  // within radius_px
  double nearest = std::numeric_limits<double>::max();
  bool at_depth = false;
  int farther = 0, nearer = 0, similar = 0;  // quadrant bit masks within surround_px
};

int Quadrants(int mask) { return (mask & 1) + ((mask >> 1) & 1) + ((mask >> 2) & 1) + ((mask >> 3) & 1); }

Surroundings Survey(const TestView& view, const Eigen::Vector2d& pixel, double z, int32_t exclude_id,
                    const TrackTransientOptions& options) {
  Surroundings s;
  const double farther = z * (1.0 + options.seen_through_margin) + options.seen_through_margin_m;
  const double nearer = z * (1.0 - options.seen_through_margin) - options.seen_through_margin_m;
  const double r2 = view.radius_px * view.radius_px, s2 = view.surround_px * view.surround_px;
  view.observed_grid.ForEachAround(pixel, [&](int slot) {
    const ObservedPoint& o = view.observed[slot];
    if (o.id == exclude_id) return;
    const double du = o.pixel.x() - pixel.x(), dv = o.pixel.y() - pixel.y(), d2 = du * du + dv * dv;
    if (d2 > s2) return;
    const int quadrant = 1 << ((du >= 0 ? 1 : 0) + (dv >= 0 ? 2 : 0));
    (o.depth > farther ? s.farther : o.depth < nearer ? s.nearer : s.similar) |= quadrant;
    if (d2 > r2) return;
    ++s.near_count;
    s.nearest = std::min(s.nearest, static_cast<double>(o.depth));
    if (std::abs(o.depth - z) <= options.support_tolerance * z) s.at_depth = true;
  });
  return s;
}

bool SeenThrough(const Surroundings& s, double z, const TrackTransientOptions& options) {
  if (s.near_count > 0) return s.nearest > z * (1.0 + options.seen_through_margin) + options.seen_through_margin_m;
  // None at the projection: all around it farther (P's silhouette would leave a side nearer or empty).
  return s.nearer == 0 && s.similar == 0 && Quadrants(s.farther) >= options.min_quadrants;
}

// `observers`: the images that observe P, ascending, each once.
TrackVotes VoteOnPoint(const std::vector<TestView>& views, const std::vector<int>& observers,
                       const Eigen::Vector3d& point, int32_t id, const TrackTransientOptions& options) {
  TrackVotes votes;
  votes.observers = static_cast<int>(observers.size());
  for (int i : observers) {
    Eigen::Vector2d pixel;
    double z;
    if (!Project(views[i], point, &pixel, &z)) continue;
    const Surroundings s = Survey(views[i], pixel, z, id, options);
    if (s.similar) continue;
    if (Quadrants(s.farther) >= options.min_quadrants)
      ++votes.floating;
    else if (Quadrants(s.nearer) >= options.min_quadrants)
      ++votes.buried;
  }
  size_t next = 0;
  for (int i = 0; i < static_cast<int>(views.size()); ++i) {
    if (next < observers.size() && observers[next] == i) {
      ++next;
      continue;
    }
    const TestView& view = views[i];
    Eigen::Vector2d pixel;
    double z;
    if (!Project(view, point, &pixel, &z)) continue;
    const Surroundings s = Survey(view, pixel, z, id, options);
    if (SeenThrough(s, z, options))
      ++votes.seen_through;
    else if (s.at_depth)
      ++votes.support;
  }
  return votes;
}

}  // namespace

bool TrackTransientOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  for (double px : {radius_px, surround_px})
    if (!(px >= 0 && px <= 128)) return fail("pixel radii must be in [0, 128] (0 = scaled with the image width)");
  if (min_quadrants < 1 || min_quadrants > 4) return fail("min_quadrants must be in [1, 4]");
  if (!(seen_through_margin >= 0) || !(seen_through_margin_m >= 0)) return fail("seen-through margins must be >= 0");
  if (!(support_tolerance >= 0 && support_tolerance < 1)) return fail("support_tolerance must be in [0, 1)");
  if (min_against < 1) return fail("min_against must be at least 1");
  if (!(min_against_ratio >= 0)) return fail("min_against_ratio must be >= 0");
  return true;
}

bool IsTransientTrack(const TrackVotes& votes, const TrackTransientOptions& options) {
  return votes.Against() >= options.min_against && votes.Against() >= options.min_against_ratio * votes.InFavour();
}

TrackTransientResult FindTransientTracks(const MapBundle& map, const TrackTransientOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("transient tracks options: " + why);
  const auto start = std::chrono::steady_clock::now();
  const int num_points = static_cast<int>(map.points.size());
  std::vector<TestView> views;
  views.reserve(map.images.size());
  for (const MapImage& image : map.images) views.push_back(MakeTestView(map, image, options));
  std::vector<std::vector<int>> observers(num_points);
  for (size_t i = 0; i < map.images.size(); ++i)
    for (int32_t id : map.images[i].point_ids)
      if (id >= 0 && id < num_points && (observers[id].empty() || observers[id].back() != static_cast<int>(i)))
        observers[id].push_back(static_cast<int>(i));
  TrackTransientResult result;
  result.votes.resize(num_points);
  result.transient.assign(num_points, 0);
  tbb::parallel_for(tbb::blocked_range<int>(0, num_points, 16), [&](const tbb::blocked_range<int>& r) {
    for (int p = r.begin(); p < r.end(); ++p) {
      result.votes[p] = VoteOnPoint(views, observers[p], map.points[p].point_in_world.cast<double>(), p, options);
      result.transient[p] = IsTransientTrack(result.votes[p], options);
    }
  });
  for (char t : result.transient) result.removed += t;
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

int64_t RemoveMapPoints(const std::vector<char>& remove, MapBundle* map) {
  if (remove.size() != map->points.size())
    throw InputError(fmt::format("RemoveMapPoints: {} flags for {} points", remove.size(), map->points.size()));
  std::vector<int32_t> new_id(map->points.size(), -1);
  size_t kept = 0;
  for (size_t k = 0; k < map->points.size(); ++k) {
    if (remove[k]) continue;
    new_id[k] = static_cast<int32_t>(kept);
    map->points[kept++] = map->points[k];
  }
  const int64_t removed = static_cast<int64_t>(map->points.size() - kept);
  map->points.resize(kept);
  for (MapImage& image : map->images)
    for (int32_t& id : image.point_ids)
      if (id >= 0) id = id < static_cast<int32_t>(new_id.size()) ? new_id[id] : -1;
  return removed;
}

std::string TrackTransientResult::Summary() const {
  return fmt::format("transient tracks: {} of {} points inconsistent with the other views ({:.1f} %), {:.2f} s",
                     removed, transient.size(), transient.empty() ? 0.0 : 100.0 * removed / transient.size(), seconds);
}

}  // namespace dnd
