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

#include "depth/baselines/ip_basic.h"
#include "depth/completion.h"
#include "mapping/floor_plane.h"

namespace dnd {

// Where the depth of a person whose feet are hidden comes from when the input has
// the segmenter's head widths (CompletionInput::person_head_width): kOff measures
// the head in the mask; kInstance uses the median learned width over the
// instance, except for instances whose widths disagree (see
// GroundContactOptions::per_pixel_spread), which are painted as kPixel does;
// kPixel paints every pixel at its own (smoothed) learned width's depth.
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
  // kInstance: an instance whose learned log widths spread (10th to 90th
  // percentile) more than this is painted per pixel: a mask that merges a near
  // person with one behind has two scales in it, one person has one (ln 2.2 = 0.8;
  // on tiny seeds 7 / 1 / 3 / 4 / 5 F 0.2119 / 0.2545 / 0.2080 / 0.4362 / 0.3719
  // -> 0.1909 / 0.2536 / 0.2035 / 0.4291 / 0.3713, while painting every instance
  // per pixel loses on seeds 1 and 3). <= 0: never.
  double per_pixel_spread = 0.8;
  // Per-pixel painting first smooths the learned widths over the instance's own
  // pixels (a normalised Gaussian of this sigma, pixels, over log widths); 0 = raw.
  double pixel_width_sigma = 8;
  // A person whose lowest pixels are free (feet visible) but whose median learned
  // head width puts it nearer than this fraction of its contact depth is painted as
  // one with hidden feet: its lowest pixels are the edge of a mask fragment (a very
  // near person whose mask falls apart), not feet on the floor. 0 = off. (Tiny
  // seed 4, a person 0.57 m away painted at 3.6 m: F 0.642 -> 0.436; seeds 1 / 3
  // 0.261 / 0.213 -> 0.255 / 0.208; 7 and 5 unchanged.)
  double contact_scale_check = 0.5;
  // A person hides the map behind it: an instance whose occluded map points
  // (CompletionInput::occluded_depth; at least `refute_min_points` of them) lie at
  // a median depth below (1 + refute_margin) x its own is no person (a segmenter's
  // false positive on a poster or a desk) and is not painted. Negative = off.
  double refute_margin = 0.05;
  int refute_min_points = 30;
  // The floor estimate from the prior when the input has no floor plane. One
  // camera's image up is the floor's normal only as far as the camera is level: the
  // cone admits a camera pitched by up to 30 degrees.
  FloorPlaneOptions floor = [] {
    FloorPlaneOptions o;
    o.max_normal_angle_deg = 30;
    return o;
  }();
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
