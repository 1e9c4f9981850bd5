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
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "depth/baselines/floor_plane.h"
#include "depth/baselines/ip_basic.h"
#include "depth/completion.h"

namespace dnd {

// Where the depth of a person whose feet are hidden comes from when the input has
// the segmenter's head widths (CompletionInput::person_head_width): kOff measures
// the head in the mask; kInstance uses the median learned width over the
// instance; kPixel paints every pixel at its own learned width's depth.
enum class LearnedHead { kOff = 0, kInstance = 1, kPixel = 2 };

struct GroundContactOptions {
  IpBasicOptions background;       // completion of the non-person pixels
  double contact_band = 0.03;      // fraction of an instance's height, counted from its lowest row,
                                   // whose pixels define the contact column (median x)
  int min_instance_pixels = 30;    // smaller instances are left to the background completion
  bool vertical_billboard = true;  // false: constant z = contact depth over the whole person
  double head_width = 0.22;        // metres; head width (ear to ear with hair) for people whose feet are
                                   // hidden. The synthetic venue's people measure 0.223 m (median, 9 %
                                   // spread, dnd synth seeds 100-103); real adults about 0.16 m.
  int min_head_pixels = 6;         // narrower heads give no estimate
  LearnedHead learned_head = LearnedHead::kInstance;
  // A person hides the map behind it: an instance whose occluded map points
  // (CompletionInput::occluded_depth; at least `refute_min_points` of them) lie at
  // a median depth below (1 + refute_margin) x its own is no person (a segmenter's
  // false positive on a poster or a desk) and is not painted. Negative = off.
  double refute_margin = 0.05;
  int refute_min_points = 30;
  FloorPlaneOptions floor;         // used when the input has no floor plane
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
  std::string depth_source;     // "contact", "head", "learned head", "contact (upper bound)", "refuted"
                                // (the map lies in front: not painted) or "background"
};

struct GroundContactReport {
  Eigen::Vector4d floor_plane_in_world = Eigen::Vector4d::Zero();
  std::string floor_source;  // "input", "estimated" or "default"
  std::vector<PersonContact> people;
};

// Needs input.person_mask (CV_16U instances or CV_8U non-zero = person, split into
// connected components); without one the result is the background completion.
// Floor: input.floor_plane_in_world, else estimated from the prior back-projected
// to the world, else z = 0. Returns a dense CV_32F map.
cv::Mat GroundContactComplete(const CompletionInput& input, const GroundContactOptions& options = {},
                              GroundContactReport* report = nullptr);

// Before completion: the instances of input->person_mask that
// PaintPeopleAtGroundContact would refute (the map they hide lies in front of
// them) leave the mask (which becomes CV_16U instances), and their occluded map
// points (input->occluded_depth) return to input->sparse_depth, so that the
// completion sees them. Returns how many instances left.
int RestoreRefutedOccluders(CompletionInput* input, const GroundContactOptions& options);

// The people part alone: paints each person instance of input.person_mask onto
// `depth` (CV_32F, the prior's size; e.g. a network's prediction) as above;
// pixels of people without a usable contact or head keep their value.
void PaintPeopleAtGroundContact(const CompletionInput& input, const GroundContactOptions& options, cv::Mat* depth,
                                GroundContactReport* report = nullptr);

}  // namespace dnd
