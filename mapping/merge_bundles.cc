#include "mapping/merge_bundles.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <set>
#include <unordered_map>

#include <fmt/format.h>

#include "core/error.h"
#include "core/timer.h"
#include "datasets/kapture.h"
#include "mapping/floor_plane.h"
#include "mapping/internal/union_find.h"

namespace dnd {
namespace {

struct Part {
  fs::path dir;
  MapBundle map;
  std::vector<std::string> core;         // "partition"."core_images" (may be empty)
  std::map<std::string, int64_t> order;  // image name -> capture index, when recorded
};

// The image a merged bundle keeps: part and index into that part's images.
struct KeptImage {
  int part = 0, image = 0;
  int64_t capture = 0;
};

bool SameCamera(const Camera& a, const Camera& b) {
  if (a.model != b.model || a.width != b.width || a.height != b.height || a.params.size() != b.params.size())
    return false;
  for (size_t i = 0; i < a.params.size(); ++i)
    if (std::abs(a.params[i] - b.params[i]) > 1e-9 * std::max(1.0, std::abs(a.params[i]))) return false;
  return true;
}

Part LoadPart(const fs::path& dir) {
  Part part;
  part.dir = dir;
  part.map = MapBundle::Load(dir);
  const nlohmann::json& info = part.map.info;
  if (info.contains("partition")) {
    const nlohmann::json& p = info["partition"];
    const std::string where = (dir / "manifest.json").string();
    try {
      if (p.contains("core_images")) part.core = p["core_images"].get<std::vector<std::string>>();
      if (p.contains("capture_index")) {
        const auto capture = p["capture_index"].get<std::vector<int64_t>>();
        if (capture.size() != part.core.size())
          throw InputError(where, 0, "partition.capture_index and partition.core_images differ in length");
        for (size_t i = 0; i < capture.size(); ++i) part.order[part.core[i]] = capture[i];
      }
    } catch (const nlohmann::json::exception& e) {
      throw InputError(where, 0, std::string("damaged partition record: ") + e.what());
    }
  }
  return part;
}

// The parts must describe one venue the same way; the first part is the reference.
void CheckCompatible(const std::vector<Part>& parts) {
  const MapBundle& ref = parts[0].map;
  auto field = [](const MapBundle& m, const char* key) {
    return m.info.is_object() && m.info.contains(key) ? m.info[key] : nlohmann::json();
  };
  auto features = [](const MapBundle& m) {
    return m.info.is_object() && m.info.contains("options") && m.info["options"].contains("features")
               ? m.info["options"]["features"]
               : nlohmann::json();
  };
  for (size_t p = 1; p < parts.size(); ++p) {
    const MapBundle& map = parts[p].map;
    const std::string what = parts[p].dir.string();
    for (const auto& [id, camera] : map.cameras) {
      const auto it = ref.cameras.find(id);
      if (it != ref.cameras.end() && !SameCamera(it->second, camera))
        throw InputError(what, 0,
                         fmt::format("camera {} differs from {}'s (model, size or intrinsics): the bundles are not "
                                     "one recording",
                                     id, parts[0].dir.string()));
    }
    if (features(map) != features(ref))
      throw InputError(what, 0,
                       "feature options differ from " + parts[0].dir.string() +
                           "'s (options.features): their descriptors and keypoints would not match");
    for (const char* key : {"source", "poses"})
      if (field(map, key) != field(ref, key))
        throw InputError(what, 0,
                         fmt::format("{} '{}' differs from {}'s '{}'", key, field(map, key).dump(),
                                     parts[0].dir.string(), field(ref, key).dump()));
  }
}

// Each image once: its owner's copy, in capture order where recorded.
std::vector<KeptImage> ChooseImages(const std::vector<Part>& parts, std::map<std::string, int>* owner_of) {
  std::map<std::string, int> owner;
  for (size_t p = 0; p < parts.size(); ++p)
    for (const std::string& name : parts[p].core) {
      const auto [it, fresh] = owner.emplace(name, static_cast<int>(p));
      if (!fresh && it->second != static_cast<int>(p))
        throw InputError(parts[p].dir.string(), 0,
                         fmt::format("image {} is a core image of both {} and {}", name, parts[it->second].dir.string(),
                                     parts[p].dir.string()));
    }
  std::vector<std::set<std::string>> names(parts.size());
  for (size_t p = 0; p < parts.size(); ++p)
    for (const MapImage& image : parts[p].map.images) names[p].insert(image.name);
  std::vector<KeptImage> kept;
  std::map<std::string, int> taken;
  for (size_t p = 0; p < parts.size(); ++p)
    for (size_t i = 0; i < parts[p].map.images.size(); ++i) {
      const std::string& name = parts[p].map.images[i].name;
      // An owner that did not keep the image (it observed no point there) yields it to the first part that has it.
      const auto it = owner.find(name);
      const int keeper = it != owner.end() && names[it->second].count(name) ? it->second : -1;
      if (keeper >= 0 ? keeper != static_cast<int>(p) : taken.count(name) > 0) continue;
      taken[name] = static_cast<int>(p);
      const auto order = parts[p].order.find(name);
      // Unrecorded capture order: after the recorded ones, in part order.
      const int64_t capture =
          order != parts[p].order.end() ? order->second : (int64_t{1} << 40) + static_cast<int64_t>(kept.size());
      kept.push_back({static_cast<int>(p), static_cast<int>(i), capture});
    }
  std::stable_sort(kept.begin(), kept.end(),
                   [](const KeptImage& a, const KeptImage& b) { return a.capture < b.capture; });
  *owner_of = taken;
  return kept;
}

// Joins the parts' copies of each point through their shared images, then stores
// each joined point once. Fills the kept images' point ids.
void MergePoints(const std::vector<Part>& parts, const std::vector<KeptImage>& kept, MapBundle* merged,
                 MapMergeReport* report) {
  std::vector<size_t> offset(parts.size() + 1, 0);
  for (size_t p = 0; p < parts.size(); ++p) offset[p + 1] = offset[p] + parts[p].map.points.size();
  internal::UnionFind groups(offset.back());
  std::unordered_map<std::string, std::vector<std::pair<int, int>>> copies;  // image name -> (part, image)
  for (size_t p = 0; p < parts.size(); ++p)
    for (size_t i = 0; i < parts[p].map.images.size(); ++i)
      copies[parts[p].map.images[i].name].push_back({static_cast<int>(p), static_cast<int>(i)});
  for (const auto& [name, list] : copies) {
    if (list.size() < 2) continue;
    const MapImage& first = parts[list[0].first].map.images[list[0].second];
    for (size_t c = 1; c < list.size(); ++c) {
      const MapImage& other = parts[list[c].first].map.images[list[c].second];
      if (other.keypoints.size() != first.keypoints.size()) {
        ++report->keypoint_mismatches;
        continue;
      }
      for (size_t k = 0; k < first.point_ids.size(); ++k) {
        const int32_t a = first.point_ids[k], b = other.point_ids[k];
        if (a >= 0 && b >= 0) groups.Join(offset[list[0].first] + a, offset[list[c].first] + b);
      }
    }
  }
  // Merged ids in the order the kept images first observe them.
  std::unordered_map<size_t, int32_t> merged_id;
  std::vector<std::vector<int32_t>> point_ids(kept.size());
  std::vector<uint32_t> observations;
  for (size_t m = 0; m < kept.size(); ++m) {
    const MapImage& image = parts[kept[m].part].map.images[kept[m].image];
    point_ids[m].assign(image.point_ids.size(), -1);
    std::vector<int32_t> seen;  // one keypoint per point and image, as a single build keeps it
    for (size_t k = 0; k < image.point_ids.size(); ++k) {
      if (image.point_ids[k] < 0) continue;
      const size_t root = groups.Find(offset[kept[m].part] + image.point_ids[k]);
      const auto [it, fresh] = merged_id.emplace(root, static_cast<int32_t>(observations.size()));
      if (fresh) observations.push_back(0);
      if (std::find(seen.begin(), seen.end(), it->second) != seen.end()) continue;
      seen.push_back(it->second);
      point_ids[m][k] = it->second;
      ++observations[it->second];
    }
  }
  struct Sum {
    Eigen::Vector3d position = Eigen::Vector3d::Zero();
    double weight = 0.0, error = 0.0;
    int64_t best_track = -1;
    Eigen::Matrix<uint8_t, 3, 1> color = Eigen::Matrix<uint8_t, 3, 1>::Zero();
  };
  std::vector<Sum> sums(observations.size());
  for (size_t p = 0; p < parts.size(); ++p)
    for (size_t j = 0; j < parts[p].map.points.size(); ++j) {
      const auto it = merged_id.find(groups.Find(offset[p] + j));
      if (it == merged_id.end()) {
        ++report->points_unobserved;
        continue;
      }
      const MapPoint& point = parts[p].map.points[j];
      Sum& sum = sums[it->second];
      const double w = std::max<uint32_t>(point.track_length, 1);
      sum.position += w * point.point_in_world.cast<double>();
      sum.error += w * point.error;
      sum.weight += w;
      if (static_cast<int64_t>(point.track_length) > sum.best_track) {
        sum.best_track = point.track_length;
        sum.color = point.color;
      }
    }
  merged->points.resize(sums.size());
  for (size_t i = 0; i < sums.size(); ++i) {
    MapPoint& point = merged->points[i];
    point.point_in_world = (sums[i].position / sums[i].weight).cast<float>();
    point.error = static_cast<float>(sums[i].error / sums[i].weight);
    point.color = sums[i].color;
    point.track_length = observations[i];
  }
  for (size_t m = 0; m < kept.size(); ++m) merged->images[m].point_ids = std::move(point_ids[m]);
  report->points = static_cast<int64_t>(merged->points.size());
  report->points_joined = report->points_in - report->points_unobserved - report->points;
}

// One part's points per dense cell; observing views renumbered into the merged images.
void MergeDense(const std::vector<Part>& parts, const std::map<std::string, int>& merged_index, double cell_m,
                MapBundle* merged, MapMergeReport* report) {
  auto key = [cell_m](const Eigen::Vector3f& p) {
    const Eigen::Vector3d c = (p.cast<double>() / cell_m).array().floor();
    return std::array<int64_t, 3>{static_cast<int64_t>(c.x()), static_cast<int64_t>(c.y()),
                                  static_cast<int64_t>(c.z())};
  };
  std::map<std::array<int64_t, 3>, std::vector<int64_t>> counts;  // cell -> points per part
  for (size_t p = 0; p < parts.size(); ++p)
    for (const DensePoint& d : parts[p].map.dense) {
      std::vector<int64_t>& c = counts[key(d.point_in_world)];
      c.resize(parts.size(), 0);
      ++c[p];
    }
  std::map<std::array<int64_t, 3>, int> winner;
  for (const auto& [cell, c] : counts)
    winner[cell] = static_cast<int>(std::max_element(c.begin(), c.end()) - c.begin());
  for (size_t p = 0; p < parts.size(); ++p) {
    const MapBundle& map = parts[p].map;
    for (const DensePoint& d : map.dense) {
      ++report->dense_in;
      if (winner[key(d.point_in_world)] != static_cast<int>(p)) {
        ++report->dense_duplicates;
        continue;
      }
      DensePoint out = d;
      out.views.clear();
      for (uint32_t v : d.views) out.views.push_back(static_cast<uint32_t>(merged_index.at(map.images.at(v).name)));
      std::sort(out.views.begin(), out.views.end());
      out.views.erase(std::unique(out.views.begin(), out.views.end()), out.views.end());
      merged->dense.push_back(std::move(out));
    }
  }
  report->dense = static_cast<int64_t>(merged->dense.size());
}

nlohmann::json PartsRecord(const std::vector<Part>& parts) {
  nlohmann::json list = nlohmann::json::array();
  for (size_t p = 0; p < parts.size(); ++p) {
    const MapBundle& map = parts[p].map;
    nlohmann::json entry = {{"bundle", fs::absolute(parts[p].dir).lexically_normal().string()},
                            {"images", map.images.size()},
                            {"core_images", parts[p].core.size()},
                            {"points", map.points.size()},
                            {"dense_points", map.dense.size()}};
    if (map.info.contains("partition") && map.info["partition"].contains("index"))
      entry["index"] = map.info["partition"]["index"];
    if (map.info.contains("timings_s")) entry["timings_s"] = map.info["timings_s"];
    if (map.info.contains("build") && map.info["build"].contains("transients"))
      entry["transients"] = map.info["build"]["transients"];
    list.push_back(entry);
  }
  return list;
}

}  // namespace

bool MapMergeOptions::Check(std::string* why) const {
  if (!(dense_cell_m > 0.0) || !std::isfinite(dense_cell_m)) {
    if (why) *why = fmt::format("dense_cell_m must be a positive number of metres (got {})", dense_cell_m);
    return false;
  }
  return true;
}

std::string MapMergeReport::Summary() const {
  return fmt::format(
      "merged {} parts: {} images ({} duplicate copies dropped), {} points ({} of {} joined across parts, {} "
      "unobserved dropped), {} dense points ({} in overlapping cells dropped) in {:.1f} s",
      parts, images, duplicate_images, points, points_joined, points_in, points_unobserved, dense, dense_duplicates,
      seconds);
}

nlohmann::json MapMergeReport::ToJson() const {
  return {{"parts", parts},
          {"images_in", images_in},
          {"images", images},
          {"duplicate_images_removed", duplicate_images},
          {"points_in", points_in},
          {"points", points},
          {"points_joined", points_joined},
          {"points_unobserved_removed", points_unobserved},
          {"dense_points_in", dense_in},
          {"dense_points", dense},
          {"dense_duplicates_removed", dense_duplicates},
          {"keypoint_mismatches", keypoint_mismatches},
          {"seconds", seconds}};
}

MapBundle MergeMapBundles(const std::vector<fs::path>& part_dirs, const MapMergeOptions& options,
                          MapMergeReport* report_out) {
  std::string why;
  if (!options.Check(&why)) throw InputError("map merge: " + why);
  if (part_dirs.empty()) throw InputError("map merge: no bundles to merge");
  Timer timer;
  std::vector<Part> parts;
  for (const fs::path& dir : part_dirs) parts.push_back(LoadPart(dir));
  CheckCompatible(parts);
  MapMergeReport report;
  report.parts = static_cast<int>(parts.size());
  for (const Part& part : parts) {
    report.images_in += static_cast<int>(part.map.images.size());
    report.points_in += static_cast<int64_t>(part.map.points.size());
  }

  std::map<std::string, int> owner;
  const std::vector<KeptImage> kept = ChooseImages(parts, &owner);
  MapBundle merged;
  std::map<std::string, int> merged_index;
  for (const KeptImage& k : kept) {
    const Part& part = parts[k.part];
    const MapImage& image = part.map.images[k.image];
    merged.cameras[image.camera_id] = part.map.cameras.at(image.camera_id);
    merged_index[image.name] = static_cast<int>(merged.images.size());
    merged.images.push_back(image);
    const cv::Mat mask = ReadMaskIfPresent(part.dir, image.name);
    if (!mask.empty()) merged.mover_masks.emplace_back(image.name, mask);
  }
  report.images = static_cast<int>(merged.images.size());
  report.duplicate_images = report.images_in - report.images;
  MergePoints(parts, kept, &merged, &report);
  MergeDense(parts, merged_index, options.dense_cell_m, &merged, &report);

  std::vector<Rigid3d> cams;
  for (const MapImage& image : merged.images) cams.push_back(image.cam_from_world);
  std::vector<Eigen::Vector3d> samples;
  if (!merged.dense.empty())
    for (const DensePoint& d : merged.dense) samples.push_back(d.point_in_world.cast<double>());
  else
    for (const MapPoint& p : merged.points) samples.push_back(p.point_in_world.cast<double>());
  const VenuePlanes planes = FitVenuePlanes(samples, cams);
  if (!merged.dense.empty())
    merged.dense_blocks = std::make_shared<const DenseBlockIndex>(SortDenseIntoBlocks(&merged.dense));

  merged.info = parts[0].map.info.is_object() ? parts[0].map.info : nlohmann::json::object();
  for (const char* key : {"partition", "build", "timings_s"}) merged.info.erase(key);
  SetVenuePlanes(planes, &merged);
  merged.info["partitions"] = {{"count", parts.size()}, {"parts", PartsRecord(parts)}};
  report.seconds = timer.ElapsedMs() / 1000.0;
  merged.info["merge"] = report.ToJson();
  if (report_out) *report_out = report;
  return merged;
}

}  // namespace dnd
