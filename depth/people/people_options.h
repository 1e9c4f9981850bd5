#pragma once
// What decides who is a person and what depth a person gets, in one place
// (DESIGN.md §6, "Person masks"): the map's verdict on a mask (verification,
// refutation), the growth of learned masks through the map, the ground contact,
// the head, and the painting. CompletionOptions::people holds one for every
// completion method; the depth pipeline hands the same one to the occluder filter.
//
// Pixel-count thresholds are fractions of the image's area, so that a person is
// judged alike at every resolution: each default is its former absolute count over
// kReferenceImageArea (320 x 240, the default query size), which it gives back
// exactly there (PixelsOfArea) and 4x at 640 x 480.
#include <string>

#include <opencv2/core.hpp>

#include "mapping/floor_plane.h"

namespace dnd {

inline constexpr double kReferenceImageArea = 320.0 * 240.0;
// `area_fraction` of the pixels of an image of `image_size`, rounded to the nearest
// pixel and at least 1 for a positive fraction; 0 for 0.
int PixelsOfArea(double area_fraction, const cv::Size& image_size);

// Where the network method takes people's depth from: kContact paints each person
// of the person mask at its ground contact (depth/people/ground_contact.h) over
// the network's prediction, kNetwork keeps the network's own.
enum class PeopleDepth { kNetwork, kContact };
std::string PeopleDepthToString(PeopleDepth people);         // "network", "contact"
PeopleDepth PeopleDepthFromString(const std::string& name);  // throws InputError

// Where the depth of a person whose feet are hidden comes from when the input has
// the segmenter's head widths (CompletionInput::person_head_width): kOff measures
// the head in the mask; kInstance uses the median learned width over the
// instance, except for instances whose widths disagree (see
// PersonHeadOptions::per_pixel_spread), which are painted as kPixel does;
// kPixel paints every pixel at its own (smoothed) learned width's depth.
enum class LearnedHead { kOff = 0, kInstance = 1, kPixel = 2 };

// How one person of the mask got its depth (PersonContact::depth_source, and the
// `source` of PersonDepth and of the server's "people").
enum class PersonDepthSource { kBackground, kContact, kHead, kLearnedHead, kContactUpperBound, kRefuted };
// "background", "contact", "head", "learned head", "contact (upper bound)", "refuted".
std::string PersonDepthSourceToString(PersonDepthSource source);

// The map's verdict: a person hides the mapped surface behind it.
struct PersonVerificationOptions {
  // Occluder filter, learned masks: an instance is kept only if at least this share
  // of the prior pixels inside it fail the appearance test (AppearanceInconsistency):
  // the map's colours disagree with the image over a person, while a false positive
  // on a desk or a poster shows the mapped surface itself. Instances with fewer prior
  // pixels than min_prior_points are kept. 0 = keep every instance
  // (`--verify-masks`).
  double min_inconsistent = 0.0;
  // Counts of map points, not areas: a sparse point lands on one pixel at any image
  // size, so these do not scale with the image (scaled 4x at 640x480 they kept
  // more false people unjudged and refuted fewer: TUM dev 0.0497 -> 0.0510).
  int min_prior_points = 30;
  // Painting: an instance whose occluded map points (CompletionInput::occluded_depth;
  // at least refute_min_points of them) lie at a median depth below
  // (1 + refute_margin) x its own is no person and is not painted. Negative = off.
  double refute_margin = 0.05;
  int refute_min_points = 30;
};

// Learned masks grown through the map (occluder filter, with the segmenter's
// probabilities): a segmenter trained on one kind of camera misses the parts of
// people it has not seen (the near, border-cut torsos of a handheld query when the
// venue was mapped at robot height), but the map's colours disagree with the image
// over the whole person. So the instances grow, up to `pixels`, through the prior
// pixels that fail the appearance test (and their neighbourhood vote), bridged by
// bridge_pixels. Prior points reached are removed; reached pixels also join the
// person where the probability is above label_probability: a removed point costs
// little, painting the background at a person's depth costs much (docs/mapping.md,
// "Masks grown through the map"). pixels 0 = off (`--mask-growth`).
struct MaskGrowthOptions {
  // Pixels at any image size, unlike the areas above: scaled with the width (30 at
  // 640x480) it moved TUM fr1 dev 0.0495 -> 0.0517 (more false people grown in a
  // static room) for Bonn 0.0911 / 0.1688 -> 0.0909 / 0.1680 (docs/depth_baselines.md,
  // "Which thresholds scale with the image").
  int pixels = 15;
  int bridge_pixels = 2;
  double label_probability = 0.1;
};

// Where a standing person touches the floor.
struct PersonContactOptions {
  double band = 0.03;  // fraction of an instance's height, from its lowest row, whose pixels give the contact column
  double min_instance_area =
      30 / kReferenceImageArea;  // smaller instances are left to the background (30 px at 320 x 240)
  // The floor estimate from the prior when the input has no floor plane. One
  // camera's image up is the floor's normal only as far as the camera is level: the
  // cone admits a camera pitched by up to 30 degrees.
  FloorPlaneOptions floor = [] {
    FloorPlaneOptions o;
    o.max_normal_angle_deg = 30;
    return o;
  }();
};

// The depth of a person whose feet are hidden, from the head's width.
struct PersonHeadOptions {
  double width_m = 0.22;  // head width (ear to ear with hair). The synthetic venue's people measure 0.223 m
                          // (median, 9 % spread, dnd synth seeds 100-103); real adults about 0.16 m.
  int min_pixels = 6;     // narrower measured heads give no estimate
  LearnedHead learned = LearnedHead::kInstance;
  // kInstance: an instance whose learned log widths spread (10th to 90th percentile)
  // more than this is painted per pixel: a mask that merges a near person with one
  // behind has two scales in it, one person has one (ln 2.2 = 0.8; docs/training.md).
  // <= 0: never.
  double per_pixel_spread = 0.8;
  // Per-pixel painting first smooths the learned widths over the instance's own
  // pixels (a normalised Gaussian of this sigma, pixels, over log widths); 0 = raw.
  double pixel_width_sigma = 8;
  // A person whose lowest pixels are free (feet visible) but whose median learned
  // head width puts it nearer than this fraction of its contact depth is painted as
  // one with hidden feet: its lowest pixels are the edge of a mask fragment (a very
  // near person whose mask falls apart), not feet on the floor. 0 = off.
  double contact_scale_check = 0.5;
};

struct PersonPaintingOptions {
  PeopleDepth depth = PeopleDepth::kContact;  // network method only (`--people`)
  bool vertical_billboard = true;             // false: constant z = anchor depth over the whole person
};

struct PeopleOptions {
  PersonVerificationOptions verification;
  MaskGrowthOptions growth;
  PersonContactOptions contact;
  PersonHeadOptions head;
  PersonPaintingOptions painting;
  bool Check(std::string* why) const;
};

}  // namespace dnd
