#include "tools/partition_plan.h"

#include <algorithm>
#include <tuple>

#include <fmt/format.h>

#include "core/error.h"
#include "core/timer.h"
#include "datasets/kapture.h"
#include "localize/retrieval.h"
#include "query/map_bundle_build.h"

namespace dnd {
namespace {

constexpr const char* kPlanFormat = "dnd-partition-plan";
constexpr int kPlanVersion = 1;

}  // namespace

PartitionPlan MakePartitionPlan(const fs::path& input, const fs::path& out, const PartitionOptions& options,
                                const nlohmann::json& map_flags, const VenueTrainingOptions& venue) {
  const Kapture kapture = ReadKapture(input);
  if (!kapture.HasTrajectories())
    throw InputError((input / "sensors" / "trajectories.txt").string(), 0,
                     "--partitions splits the recording by its known camera poses, and it has none (clustering "
                     "the retrieval graph of an unposed recording is not built)");
  std::vector<const KaptureRecord*> records;
  for (const KaptureRecord& r : kapture.records_camera)
    if (kapture.Sensor(r.sensor_id).type == "camera") records.push_back(&r);
  // The capture order BuildMap uses, so that the merged images keep it.
  std::stable_sort(records.begin(), records.end(), [](const KaptureRecord* a, const KaptureRecord* b) {
    return std::tie(a->timestamp, a->sensor_id) < std::tie(b->timestamp, b->sensor_id);
  });
  std::vector<Eigen::Vector3d> centres;
  std::vector<int64_t> capture;
  std::vector<std::string> names;
  for (size_t i = 0; i < records.size(); ++i) {
    const std::optional<Rigid3d> cam_from_world = kapture.CamFromWorld(*records[i]);
    if (!cam_from_world) continue;  // BuildMap skips unposed images with known poses too
    centres.push_back(cam_from_world->Inverse().translation);
    capture.push_back(static_cast<int64_t>(i));
    names.push_back(records[i]->path);
  }
  PartitionPlan plan;
  plan.input = fs::absolute(input).lexically_normal();
  plan.out = fs::absolute(out).lexically_normal();
  plan.parts_dir = plan.out.string() + ".parts";
  plan.options = options;
  plan.map_flags = map_flags;
  plan.venue = venue;
  for (const RecordingPartition& rp : PartitionRecording(centres, options)) {
    PartitionPlan::Part part;
    part.index = rp.index;
    for (int i : rp.images) part.images.push_back(names[i]);
    for (int i : rp.core) {
      part.core_images.push_back(names[i]);
      part.capture_index.push_back(capture[i]);
    }
    plan.parts.push_back(std::move(part));
  }
  return plan;
}

void WritePartitionPlan(const PartitionPlan& plan) {
  nlohmann::json parts = nlohmann::json::array();
  for (const PartitionPlan::Part& p : plan.parts)
    parts.push_back(
        {{"index", p.index}, {"images", p.images}, {"core_images", p.core_images}, {"capture_index", p.capture_index}});
  const nlohmann::json j = {{"format", kPlanFormat},
                            {"version", kPlanVersion},
                            {"input", plan.input.string()},
                            {"out", plan.out.string()},
                            {"parts_dir", plan.parts_dir.string()},
                            {"partitions", plan.parts.size()},
                            {"images_per_partition", plan.options.images_per_partition},
                            {"overlap_m", plan.options.overlap_m},
                            {"min_images", plan.options.min_images},
                            {"map_flags", plan.map_flags},
                            {"venue_training", plan.venue},
                            {"parts", parts}};
  WriteTextFile(plan.File(), j.dump(1) + "\n");
}

PartitionPlan ReadPartitionPlan(const fs::path& file) {
  const std::string text = ReadTextFile(file);
  PartitionPlan plan;
  try {
    const nlohmann::json j = nlohmann::json::parse(text);
    if (j.value("format", "") != kPlanFormat || j.value("version", 0) != kPlanVersion)
      throw InputError(
          file.string(), 0,
          fmt::format("not a partition plan of version {} (written by dnd map --partitions)", kPlanVersion));
    plan.input = j.at("input").get<std::string>();
    plan.out = j.at("out").get<std::string>();
    plan.parts_dir = j.at("parts_dir").get<std::string>();
    plan.options.partitions = j.at("partitions").get<int>();
    plan.options.images_per_partition = j.at("images_per_partition").get<int>();
    plan.options.overlap_m = j.at("overlap_m").get<double>();
    plan.options.min_images = j.at("min_images").get<int>();
    plan.map_flags = j.at("map_flags");
    plan.venue = j.at("venue_training").get<VenueTrainingOptions>();
    for (const nlohmann::json& p : j.at("parts")) {
      PartitionPlan::Part part;
      part.index = p.at("index").get<int>();
      part.images = p.at("images").get<std::vector<std::string>>();
      part.core_images = p.at("core_images").get<std::vector<std::string>>();
      part.capture_index = p.at("capture_index").get<std::vector<int64_t>>();
      if (part.index != static_cast<int>(plan.parts.size()) || part.core_images.size() != part.capture_index.size())
        throw InputError(file.string(), 0, fmt::format("damaged partition plan: part {}", part.index));
      plan.parts.push_back(std::move(part));
    }
  } catch (const nlohmann::json::exception& e) {
    throw InputError(file.string(), 0, std::string("damaged partition plan: ") + e.what());
  }
  if (plan.parts.empty()) throw InputError(file.string(), 0, "damaged partition plan: no parts");
  return plan;
}

nlohmann::json PartitionRecord(const PartitionPlan& plan, int index) {
  const PartitionPlan::Part& part = plan.parts.at(index);
  return {{"index", index},
          {"count", plan.parts.size()},
          {"overlap_m", plan.options.overlap_m},
          {"plan", plan.File().string()},
          {"images", part.images.size()},
          {"core_images", part.core_images},
          {"capture_index", part.capture_index}};
}

MapMergeReport MergeIntoBundle(const std::vector<fs::path>& part_dirs, const fs::path& out,
                               const MergeJobOptions& options) {
  MapMergeReport merge_report;
  MapBundle map = MergeMapBundles(part_dirs, options.merge, &merge_report);
  MapBuildReport report;
  report.source = map.info.value("source", "");
  report.poses = map.info.value("poses", "");
  report.images_total = merge_report.images_in;
  report.points = map.points.size();
  report.dense_points = map.dense.size();
  for (const MapImage& image : map.images) {
    const int64_t observed =
        std::count_if(image.point_ids.begin(), image.point_ids.end(), [](int32_t id) { return id >= 0; });
    report.observations += observed;
    report.images_registered += observed > 0;
  }
  // The segmenter learns from the parts' mover masks, as from a single build's; the
  // counts are the parts' sums (an overlap image's pixels were tested in each part).
  for (const nlohmann::json& part : map.info["partitions"]["parts"]) {
    if (!part.contains("transients") || !part["transients"].contains("cells_tested")) continue;
    const nlohmann::json& t = part["transients"];
    report.transients.ran = true;
    report.transients.cells_tested += t.value("cells_tested", int64_t{0});
    report.transients.cells_transient += t.value("cells_transient", int64_t{0});
    report.transients.keypoints_unlifted += t.value("keypoints_unlifted", int64_t{0});
    report.transients.sparse_removed += t.value("sparse_points_removed", int64_t{0});
    report.transients.dense_removed += t.value("dense_points_removed", int64_t{0});
    report.transients.seconds += t.value("seconds", 0.0);
  }
  for (const auto& [name, mask] : map.mover_masks) {
    report.transients.mask_pixels += cv::countNonZero(mask);
    ++report.transients.masked_images;
  }
  report.stage_seconds.push_back({"merge", merge_report.seconds});
  Timer timer;
  BuildRetrievalIndex(&map);
  report.stage_seconds.push_back({"retrieval_index", timer.ElapsedMs() / 1000.0});
  report.notes.push_back(merge_report.Summary());
  map.info["build"] = report.ToJson();
  StagedBundleStep train_venue;
  if (options.venue_training)
    train_venue = [&options](const fs::path& bundle, MapBuildReport* r) {
      TrainVenueSegmenter(options.venue, bundle, r);
      TrainVenueNetwork(options.venue, bundle, r);
    };
  SaveMapBundle(map, out, &report, train_venue);
  if (!options.json.empty()) WriteTextFile(options.json, merge_report.ToJson().dump(2) + "\n");
  return merge_report;
}

}  // namespace dnd
