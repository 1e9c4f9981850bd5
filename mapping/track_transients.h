#pragma once
// Transient removal for image-only (SfM) maps, without masks: which triangulated
// points are not consistent with the other mapping views (people who walked
// through the mapping run, and matches that triangulated off every surface). The
// depth-sourced maps have fusion/transient_removal.h, which votes with the
// recording's depth maps; an SfM map has no depth maps, but every database image
// measured sparse depths where it observed points (the points at their depth in it).
//
// A point P is put to every database image V:
//  - V does not observe P, and where P projects (inside the image, in front of the
//    camera) V's observed points within radius_px are all clearly farther (by
//    seen_through_margin, relative, plus seen_through_margin_m), or, with none that
//    near, those within surround_px are all clearly farther and lie in at least
//    min_quadrants of the four quadrants around the projection: V looked through
//    P's position at a farther surface: seen through (against).
//  - V does not observe P and has an observed point at P's depth (within
//    support_tolerance) within radius_px: V saw a surface there (in favour).
//  - V observes P: in favour, unless V's other observed points within surround_px
//    of P are all clearly farther (P floats in front of everything around it) or
//    all clearly nearer (P lies behind the surface V sees there), in
//    min_quadrants quadrants: against.
// P is transient with at least min_against votes against, at least
// min_against_ratio times those in favour. A view that says nothing (P outside it,
// occluded, no observed points near it) does not vote.
//
// Frames and units: poses are cam_from_world, metres; pixels follow the OpenCV
// convention and go through the camera model (distortion included).
#include <cstdint>
#include <string>
#include <vector>

#include "mapping/map_bundle.h"

namespace dnd {

struct TrackTransientOptions {
  // Pixel radii at the image's resolution; 0 = scaled with the image width (the
  // values in brackets are those at 320 px).
  double radius_px = 0;                 // [4] observed points that speak for V at P's projection (width / 80)
  double surround_px = 0;               // [27] observed points around P's projection (width / 12)
  int min_quadrants = 3;                // of 4: how far round P "all around" must reach
  double seen_through_margin = 0.10;    // relative: clearly farther than z (1 + margin) + margin_m
  double seen_through_margin_m = 0.05;  // metres
  double support_tolerance = 0.05;      // relative: an observed point of V at P's depth
  int min_against = 2;
  double min_against_ratio = 0.75;
  bool Check(std::string* why) const;
};

// What the database images said about one point.
struct TrackVotes {
  int observers = 0;     // images that observe the point (its track)
  int seen_through = 0;  // images that looked through it at a farther surface
  int support = 0;       // images that do not observe it and saw a surface at its depth
  int floating = 0;      // observers whose points around it are all farther
  int buried = 0;        // observers whose points around it are all nearer
  int Against() const { return seen_through + floating + buried; }
  int InFavour() const { return observers - floating - buried + support; }
};

struct TrackTransientResult {
  std::vector<TrackVotes> votes;  // per map point
  std::vector<char> transient;    // per map point: 1 = transient
  int64_t removed = 0;            // transient points
  double seconds = 0.0;
  std::string Summary() const;  // one line
};

// Votes on every point of `map` (map.points, with the observations in
// map.images[].point_ids and the images' keypoints; map.dense is not read). Throws InputError on invalid options or an
// image whose camera is missing. Same input -> same output (runs on the TBB pool).
TrackTransientResult FindTransientTracks(const MapBundle& map, const TrackTransientOptions& options);

// Whether `votes` make a point transient under `options`.
bool IsTransientTrack(const TrackVotes& votes, const TrackTransientOptions& options);

// Removes map.points[k] where remove[k] is set, renumbering the images' point ids
// (the removed points' keypoints get -1). Returns how many were removed. Throws
// InputError when `remove` does not have one entry per point.
int64_t RemoveMapPoints(const std::vector<char>& remove, MapBundle* map);

}  // namespace dnd
