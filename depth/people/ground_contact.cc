#include "depth/people/ground_contact.h"

#include <algorithm>
#include <map>

#include "core/error.h"
#include "depth/people/internal/mask_ops.h"
#include "depth/people/internal/people_painter.h"

namespace dnd {

bool GroundContactOptions::Check(std::string* why) const {
  if (!background.Check(why) || !people.Check(why)) return false;
  if (!(min_depth > 0 && max_depth > min_depth)) {
    if (why) *why = "need 0 < min_depth < max_depth";
    return false;
  }
  return true;
}

namespace {

std::optional<Plane3d> ChooseFloor(const CompletionInput& input, const GroundContactOptions& options,
                                   std::string* source) {
  if (input.floor_plane_in_world) {
    *source = "input";
    return *input.floor_plane_in_world;
  }
  std::vector<Eigen::Vector3d> points_in_world;
  const Rigid3d world_from_cam = input.cam_from_world.Inverse();
  for (int v = 0; v < input.sparse_depth.rows; ++v)
    for (int u = 0; u < input.sparse_depth.cols; ++u) {
      const float d = input.sparse_depth.at<float>(v, u);
      if (d > 0) points_in_world.push_back(world_from_cam * (input.camera.CamFromImg({u, v}) * d));
    }
  if (const std::optional<Eigen::Vector3d> up = CameraUpDirection({input.cam_from_world}))
    if (const std::optional<FloorPlane> floor =
            EstimateFloorPlane(points_in_world, *up, options.people.contact.floor)) {
      *source = "estimated";
      return floor->plane;
    }
  *source = "none";
  return std::nullopt;
}

void CheckPersonMaskSize(const CompletionInput& input) {
  if (!input.person_mask.empty() && input.person_mask.size() != input.sparse_depth.size())
    throw InputError("ground contact: person_mask size differs from the depth's");
}

}  // namespace

int RestoreRefutedOccluders(CompletionInput* input, const GroundContactOptions& options,
                            std::vector<PersonContact>* refuted) {
  if (input->person_mask.empty() || input->occluded_depth.empty() || options.people.verification.refute_margin < 0)
    return 0;
  CheckPersonMaskSize(*input);
  // New buffers: the input's mats usually share theirs with the caller's.
  const cv::Mat labels = InstanceLabels(input->person_mask);
  input->person_mask = cv::Mat();
  labels.convertTo(input->person_mask, CV_16U);
  input->sparse_depth = input->sparse_depth.clone();
  cv::Mat scratch(input->sparse_depth.size(), CV_32F, cv::Scalar(0));
  GroundContactReport report;
  PaintPeopleAtGroundContact(*input, options, &scratch, &report);
  int restored = 0;
  for (const PersonContact& person : report.people) {
    if (person.depth_source != PersonDepthSource::kRefuted) continue;
    const cv::Mat pixels = input->person_mask == person.instance;
    input->occluded_depth.copyTo(input->sparse_depth, pixels & (input->occluded_depth > 0));
    input->person_mask.setTo(0, pixels);
    if (refuted) refuted->push_back(person);
    ++restored;
  }
  return restored;
}

cv::Mat GroundContactComplete(const CompletionInput& given, const GroundContactOptions& options,
                              GroundContactReport* report) {
  std::string why;
  if (!options.Check(&why)) throw InputError("GroundContactOptions: " + why);
  if (given.sparse_depth.type() != CV_32FC1) throw InputError("GroundContactComplete: depth must be CV_32FC1");
  CheckPersonMaskSize(given);
  CompletionInput input = given;
  std::vector<PersonContact> refuted;
  RestoreRefutedOccluders(&input, options, &refuted);
  cv::Mat background_prior = input.sparse_depth.clone();
  if (!input.person_mask.empty()) background_prior.setTo(0, input.person_mask > 0);
  cv::Mat dense = IpBasicComplete(background_prior, options.background);
  PaintPeopleAtGroundContact(input, options, &dense, report);
  if (report) report->people.insert(report->people.end(), refuted.begin(), refuted.end());
  return dense;
}

void PaintPeopleAtGroundContact(const CompletionInput& input, const GroundContactOptions& options, cv::Mat* dense,
                                GroundContactReport* report) {
  std::string why;
  if (!options.Check(&why)) throw InputError("GroundContactOptions: " + why);
  if (!dense || dense->type() != CV_32FC1 || dense->size() != input.sparse_depth.size())
    throw InputError("PaintPeopleAtGroundContact: depth must be CV_32FC1 of the prior's size");
  CheckPersonMaskSize(input);
  GroundContactReport local_report;
  GroundContactReport& out = report ? *report : local_report;
  out.people.clear();
  if (input.person_mask.empty()) return;
  out.floor_plane_in_world = ChooseFloor(input, options, &out.floor_source);
  if (!out.floor_plane_in_world) return;
  const cv::Mat labels = InstanceLabels(input.person_mask);
  const std::map<int, InstancePixels> instances = CollectInstances(labels);
  PeoplePainter painter(input, options, labels, input.cam_from_world * *out.floor_plane_in_world, dense);
  painter.PaintAll(instances, &out.people);
}

std::vector<PersonDepth> PersonDepths(const GroundContactReport& report) {
  std::vector<PersonDepth> people;
  people.reserve(report.people.size());
  for (const PersonContact& p : report.people)
    people.push_back({p.instance, p.pixels, p.depth, PersonDepthSourceToString(p.depth_source)});
  std::sort(people.begin(), people.end(),
            [](const PersonDepth& a, const PersonDepth& b) { return a.instance < b.instance; });
  return people;
}

}  // namespace dnd
