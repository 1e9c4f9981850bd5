// The SfM track test (mapping/track_transients.h) against ground truth, on a map
// built with `dnd map --source sfm --keep-transients` from a synthetic venue: the
// baseline in the same run is that map as it is ("before"), then the test's
// removal ("after"). Per point, from the dataset's scene.json and GT masks:
//  - floating: inside the hall, farther than max(0.25 m, 20 % of its distance to
//    the nearest observing camera) from every static surface (in front of a wall,
//    where a query would see it as a ghost);
//  - off_outside: as far off, but outside the hall (behind a wall, under the floor);
//  - on_surface: within 5 cm of a static surface;
//  - walking / standing: at least half of its observations inside the GT person
//    masks, of a person who walks (or stands still the whole run: no test of the
//    recording against itself can see that one leave).
// Dense points (--mvs maps) are counted on people when a mapping view sees them
// inside its GT person mask at the GT depth there.
// Prints JSON. --csv FILE: one line per point with its votes; --out MAP2: the map
// without the removed points (the bundle BuildMap would have written, for dnd depth
// / localize); --oracle-rel R: remove the points off every surface by more than R
// times their range instead of the test's (the best a removal could do).
//
// Usage: sfm_transients_bench --map MAP --dataset DS --gt-masks DIR [--csv FILE] [--out MAP2]
//          [--oracle-rel R] [--radius PX] [--surround PX] [--quadrants N] [--margin R]
//          [--margin-m M] [--tolerance R] [--min-against N] [--ratio R]
// DIR holds masks/<image>.png: DS's mapping run rendered with masks (the same seed
// without --no-mapping-masks renders the same images).
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <set>
#include <string>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "datasets/kapture.h"
#include "datasets/synth/person_points.h"
#include "mapping/map_bundle.h"
#include "mapping/surface_distance.h"
#include "mapping/track_transients.h"

using namespace dnd;

namespace {

struct PointLabel {
  double distance_m = 0;  // to the nearest static surface
  double range_m = 1e9;   // to the nearest observing camera
  bool inside = false;    // inside the hall's box
  int observations = 0, in_mask = 0, in_standing = 0;
  bool Person() const { return observations > 0 && 2 * in_mask >= observations; }
  bool Standing() const { return Person() && 2 * in_standing >= in_mask; }
  bool OffSurface() const { return distance_m > std::max(0.25, 0.2 * range_m); }
};

std::set<int> StandingPeople(const nlohmann::json& scene) {
  std::set<int> standing;
  for (const auto& spec : scene["people_specs"])
    if (spec["speed"].get<double>() <= 0 || spec["path"].size() < 2) standing.insert(spec["id"].get<int>());
  return standing;
}

std::vector<PointLabel> LabelPoints(const MapBundle& map, const AnalyticScene& scene, const nlohmann::json& scene_json,
                                    const fs::path& gt_masks) {
  const std::set<int> standing = StandingPeople(scene_json);
  const auto& hall = scene_json["hall"];
  std::vector<PointLabel> labels(map.points.size());
  for (const MapImage& im : map.images) {
    const cv::Mat mask = ReadMaskIfPresent(gt_masks, im.name);
    for (size_t k = 0; k < im.point_ids.size(); ++k) {
      const int id = im.point_ids[k];
      if (id < 0) continue;
      PointLabel& l = labels[id];
      ++l.observations;
      l.range_m = std::min(
          l.range_m, (CameraCenterInWorld(im.cam_from_world) - map.points[id].point_in_world.cast<double>()).norm());
      if (mask.empty()) continue;
      const int x = std::clamp(static_cast<int>(std::lround(im.keypoints[k].pt.x)), 0, mask.cols - 1);
      const int y = std::clamp(static_cast<int>(std::lround(im.keypoints[k].pt.y)), 0, mask.rows - 1);
      const int person = mask.at<uint16_t>(y, x);
      l.in_mask += person > 0;
      l.in_standing += person > 0 && standing.count(person);
    }
  }
  for (size_t p = 0; p < map.points.size(); ++p) {
    const Eigen::Vector3d x = map.points[p].point_in_world.cast<double>();
    labels[p].distance_m = scene.DistanceToSurface(x);
    labels[p].inside = true;
    for (int a = 0; a < 3; ++a)
      labels[p].inside = labels[p].inside && x[a] > hall["min"][a].get<double>() && x[a] < hall["max"][a].get<double>();
  }
  return labels;
}

nlohmann::json Census(const std::vector<PointLabel>& labels, const std::vector<char>& removed) {
  int64_t points = 0, floating = 0, off_outside = 0, on_surface = 0, walking = 0, standing = 0;
  for (size_t p = 0; p < labels.size(); ++p) {
    if (removed[p]) continue;
    const PointLabel& l = labels[p];
    ++points;
    if (l.Person()) {
      ++(l.Standing() ? standing : walking);
    } else if (l.OffSurface()) {
      ++(l.inside ? floating : off_outside);
    }
    on_surface += l.distance_m < 0.05;
  }
  return {{"points", points},         {"floating", floating}, {"off_outside", off_outside},
          {"on_surface", on_surface}, {"walking", walking},   {"standing", standing}};
}

// Dense points on people: seen by a mapping view inside its GT mask at the GT depth.
nlohmann::json DenseCensus(const MapBundle& map, const fs::path& dataset, const fs::path& gt_masks,
                           const std::set<int>& standing) {
  const GtPersonPoints people(dataset / "mapping", gt_masks);
  int64_t person = 0, walking = 0;
  for (const DensePoint& dp : map.dense) {
    const int id = people.PersonAt(dp.point_in_world.cast<double>());
    if (id == 0) continue;
    ++person;
    walking += !standing.count(id);
  }
  return {{"points", map.dense.size()}, {"on_people", person}, {"on_walking_people", walking}};
}

void WriteCsv(const std::string& path, const std::vector<PointLabel>& labels, const TrackTransientResult& result) {
  std::ofstream out(path);
  out << "id,person,standing,inside,distance_m,range_m,observers,seen_through,support,floating,buried,transient\n";
  for (size_t p = 0; p < labels.size(); ++p) {
    const PointLabel& l = labels[p];
    const TrackVotes& v = result.votes[p];
    out << p << ',' << l.Person() << ',' << l.Standing() << ',' << l.inside << ',' << l.distance_m << ',' << l.range_m
        << ',' << v.observers << ',' << v.seen_through << ',' << v.support << ',' << v.floating << ',' << v.buried
        << ',' << static_cast<int>(result.transient[p]) << '\n';
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::string map_dir, dataset, gt_masks, csv, out_dir;
  double oracle_rel = 0;
  TrackTransientOptions options;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    const char* v = argv[i + 1];
    if (a == "--map")
      map_dir = v;
    else if (a == "--dataset")
      dataset = v;
    else if (a == "--gt-masks")
      gt_masks = v;
    else if (a == "--csv")
      csv = v;
    else if (a == "--out")
      out_dir = v;
    else if (a == "--oracle-rel")
      oracle_rel = std::atof(v);
    else if (a == "--radius")
      options.radius_px = std::atof(v);
    else if (a == "--surround")
      options.surround_px = std::atof(v);
    else if (a == "--quadrants")
      options.min_quadrants = std::atoi(v);
    else if (a == "--margin")
      options.seen_through_margin = std::atof(v);
    else if (a == "--margin-m")
      options.seen_through_margin_m = std::atof(v);
    else if (a == "--tolerance")
      options.support_tolerance = std::atof(v);
    else if (a == "--min-against")
      options.min_against = std::atoi(v);
    else if (a == "--ratio")
      options.min_against_ratio = std::atof(v);
    else {
      std::fprintf(stderr, "sfm_transients_bench: unknown flag %s\n", a.c_str());
      return 2;
    }
  }
  if (map_dir.empty() || dataset.empty() || gt_masks.empty()) {
    std::fprintf(stderr,
                 "usage: sfm_transients_bench --map MAP --dataset DS --gt-masks DIR [--csv FILE] [--out MAP2]\n");
    return 2;
  }
  try {
    MapBundle map = MapBundle::Load(map_dir);
    const AnalyticScene scene = AnalyticScene::Load(fs::path(dataset) / "scene.json");
    const nlohmann::json scene_json = nlohmann::json::parse(ReadTextFile(fs::path(dataset) / "scene.json"));
    const std::vector<PointLabel> labels = LabelPoints(map, scene, scene_json, gt_masks);
    const TrackTransientResult result = FindTransientTracks(map, options);
    std::vector<char> removed = result.transient;
    if (oracle_rel > 0)
      for (size_t p = 0; p < labels.size(); ++p) removed[p] = labels[p].distance_m > oracle_rel * labels[p].range_m;
    nlohmann::json j;
    j["map"] = map_dir;
    j["before"] = Census(labels, std::vector<char>(labels.size(), 0));
    j["after"] = Census(labels, removed);
    j["removed"] = std::count(removed.begin(), removed.end(), 1);
    j["seconds"] = result.seconds;
    if (!map.dense.empty()) j["dense"] = DenseCensus(map, fs::path(dataset), gt_masks, StandingPeople(scene_json));
    std::printf("%s\n", j.dump().c_str());
    if (!csv.empty()) WriteCsv(csv, labels, result);
    if (!out_dir.empty()) {
      RemoveMapPoints(removed, &map);
      map.Save(out_dir);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "sfm_transients_bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
