#pragma once
// How well a segmenter already explains a recording's people: its instances against
// the mover masks the map's transient test derived for the mapping frames (a frame
// without a mask shows nobody). dnd map uses it to decide whether the venue needs a
// segmenter of its own (tools/venue_training.h).
#include "core/fs.h"
#include "depth/people/person_segmenter.h"

namespace dnd {

struct SegmenterAgreement {
  MaskOverlap overlap;  // summed over the frames scored
  int frames = 0;
};

// Scores `segmenter` (at its own options) on up to `max_frames` camera records of
// the kapture at `recording`, evenly spaced in record order, against the masks
// under `masks_root` (MaskPath). Masks of another size than the image are resized
// (nearest). Throws InputError naming the file on an unreadable image or mask, and
// when max_frames < 1.
SegmenterAgreement MeasureSegmenterAgreement(const PersonSegmenter& segmenter, const fs::path& recording,
                                             const fs::path& masks_root, int max_frames);

}  // namespace dnd
