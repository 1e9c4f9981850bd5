#pragma once
// Analytic people model: a standing person's depth is the floor's depth at the
// point where the person touches it (the idea behind the DnD paper's normal-guided
// scale constraint, used here without learning). The background is completed from
// the prior (IP-Basic); each person instance of the mask is then painted as a
// vertical billboard standing on the floor at its ground contact: the contact
// point is where the ray through the instance's lowest pixels meets the floor
// plane, and the billboard faces the camera (its normal is the horizontal part of
// the viewing direction), so for a level camera every person pixel gets the
// contact depth.
// When the contact is not visible (the person is cut by the image's bottom border,
// or stands behind another person whose mask continues right below its lowest
// pixels), the ray through the lowest pixels meets the floor beyond the person, so
// the depth comes from the head instead: z = f * head_width / head width in pixels
// (the head is the widest part of the mask above the neck), never nearer than the
// person in front. Without a measurable head the contact depth stays (an upper
// bound).
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "depth/baselines/ip_basic.h"
#include "depth/completion.h"
#include "depth/people/people_options.h"

namespace dnd {

// The analytic people model's options: the people's (verification, contact, head,
// painting; PeopleOptions) with the background's completion and the depth range.
struct GroundContactOptions {
  IpBasicOptions background;  // completion of the non-person pixels
  PeopleOptions people;
  double min_depth = 0.1, max_depth = 20.0;  // metres; contacts outside are rejected
  bool Check(std::string* why) const;
};

struct PersonContact {
  int instance = 0;          // mask value (or connected-component index for 8-bit masks)
  int pixels = 0;
  Eigen::Vector2d contact_pixel = Eigen::Vector2d::Zero();  // OpenCV pixel convention
  double contact_depth = 0;  // metres, z in the camera; 0 when the ray misses the floor
  bool touches_border = false;  // lowest row on the image border: the real contact is hidden
  bool occluded_below = false;  // another person's mask right below the lowest pixels
  double head_width_px = 0;     // measured head width (0 = none)
  double depth = 0;             // metres, z painted at the anchor (0 = left to the background)
  // kRefuted: the map lies in front, not painted; kBackground: left to the background.
  PersonDepthSource depth_source = PersonDepthSource::kBackground;
};

struct GroundContactReport {
  std::optional<Plane3d> floor_plane_in_world;
  std::string floor_source;  // "input", "estimated" or "none" (people left to the background)
  std::vector<PersonContact> people;
};

// Needs input.person_mask (CV_16U instances or CV_8U non-zero = person, split into
// connected components); without one the result is the background completion.
// Floor: input.floor_plane_in_world, else estimated from the prior back-projected
// to the world (mapping/floor_plane.h, up from the camera's image up), else none:
// the people are left to the background completion. Returns a dense CV_32F map; the report lists every
// instance, those refuted before completion (RestoreRefutedOccluders) last.
cv::Mat GroundContactComplete(const CompletionInput& input, const GroundContactOptions& options = {},
                              GroundContactReport* report = nullptr);

// Before completion: the instances of input->person_mask that
// PaintPeopleAtGroundContact would refute (the map they hide lies in front of
// them) leave the mask (which becomes CV_16U instances), and their occluded map
// points (input->occluded_depth) return to input->sparse_depth, so that the
// completion sees them. Returns how many instances left; `refuted` (optional) gets
// their reports.
int RestoreRefutedOccluders(CompletionInput* input, const GroundContactOptions& options,
                            std::vector<PersonContact>* refuted = nullptr);

// The people part alone: paints each person instance of input.person_mask onto
// `depth` (CV_32F, the prior's size; e.g. a network's prediction) as above;
// pixels of people without a usable contact or head keep their value.
void PaintPeopleAtGroundContact(const CompletionInput& input, const GroundContactOptions& options, cv::Mat* depth,
                                GroundContactReport* report = nullptr);

// The report's people as DepthCompleter callers see them (completion.h), by instance.
std::vector<PersonDepth> PersonDepths(const GroundContactReport& report);

}  // namespace dnd
