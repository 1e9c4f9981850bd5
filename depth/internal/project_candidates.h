#pragma once
// The first half of the depth prior (MapReprojector::Reproject): the map's points
// projected at the query's pose and put to the per-point tests (depth range, field
// of view, distortion folds, the map's visibility model, disc occlusion), giving
// the candidates the z-buffer (depth/internal/splat_zbuffer.h) draws.
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "core/camera.h"
#include "depth/internal/field_of_view.h"
#include "depth/internal/map_visibility.h"
#include "depth/internal/pixel_projection.h"
#include "depth/reproject_map.h"
#include "mapping/dense_blocks.h"
#include "mapping/map_bundle.h"

namespace dnd::internal {

// What one query projects with.
struct QueryView {
  const Camera* camera = nullptr;
  const ReprojectOptions* options = nullptr;
  Eigen::Matrix3d R;  // cam_from_world
  Eigen::Vector3d t;
  FieldOfView fov;
  bool distorted = false;
  const FoldFreeCells* fold_free = nullptr;  // with `distorted`
  const PixelProjection* pixel = nullptr;    // camera->ImgFromCam, inlined
  double focal = 0;
  Eigen::Vector3d center;  // the query camera's centre, world frame
};

// A point's candidate pixel after projection.
struct Projected {
  int u, v;
  float depth;
  int index;  // into the concatenation [points, dense] (MapPoints' index)
};

// Projection is independent per point. keep: 0 = out of view, 1 = drawn, 2 =
// hidden (fails a visibility test: not drawn, still occludes what is behind it).
enum : uint8_t { kOut = 0, kDrawn = 1, kHidden = 2 };

struct Candidates {
  std::vector<Projected> projected;  // sparse points first, then the dense points drawn
  std::vector<uint8_t> keep;
};

// The map's sparse points, then the dense points of the blocks in view (`blocks`:
// null for none), projected and put to the visibility test (`visibility`: null for
// none). Each block writes its own slots, so the result does not depend on how the
// work is split between threads. Fills the block and point counts of `stats`.
Candidates ProjectCandidates(const MapBundle& map, const DenseBlockIndex* blocks, const QueryView& view,
                             const MapVisibility* visibility, ReprojectStats* stats);

// Disc occlusion (see ReprojectOptions::disc_spacing_factor): discs are binned into
// image tiles by their projected extent; each drawn point is tested against the
// discs of its tile, exactly, in 3D. Marks the points a disc hides kHidden.
// Candidates from `modeled_end` on are points `visibility` does not model (no
// disc, not tested against discs).
void HideBehindDiscs(const MapBundle& map, const QueryView& view, const MapVisibility& visibility, size_t modeled_end,
                     Candidates* candidates);

}  // namespace dnd::internal
