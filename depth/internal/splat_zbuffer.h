#pragma once
// The second half of the depth prior (MapReprojector::Reproject): the candidates
// (depth/internal/project_candidates.h) drawn into a z-buffer with the
// see-through and footprint occlusion tests, and the prior's images written from
// its winners.
#include <cstdint>

#include <opencv2/core.hpp>

#include "depth/internal/map_visibility.h"
#include "depth/internal/project_candidates.h"
#include "depth/reproject_map.h"
#include "mapping/map_bundle.h"

namespace dnd::internal {

// Which candidates occlude as discs in their tangent plane (drawn by
// HideBehindDiscs) rather than as square footprints: those `visibility` models
// (before `modeled_end`) on a flat patch, when discs are on.
struct DiscTest {
  const MapVisibility* visibility = nullptr;  // null: no discs
  int64_t modeled_end = 0;
  bool operator()(const Candidates& candidates, int c) const {
    return visibility != nullptr && c < modeled_end &&
           visibility->normal(candidates.projected[c].index).squaredNorm() > 0.5f;
  }
};

// The z-buffer of the drawn points (nearest wins; `winner` holds the candidate); over
// every point in view (hidden ones too, as occluders) the nearest depth in each
// pixel's see-through window (`local_min`); and the footprint occlusion (see
// ReprojectOptions) of the points that are not discs, folded into `local_min`.
void SplatAndOcclude(const QueryView& view, const Candidates& candidates, const DiscTest& is_disc, cv::Mat* zbuffer,
                     cv::Mat* winner, cv::Mat* local_min);

// The prior's images: the z-buffer's winners that pass the see-through test.
void WritePrior(const MapBundle& map, const Candidates& candidates, const cv::Mat& zbuffer, const cv::Mat& winner,
                const cv::Mat& local_min, double see_through_ratio, SparsePrior* prior);

}  // namespace dnd::internal
