#pragma once
// COLMAP 3.8's image_registrator as the baseline of dnd's localiser, two ways
// (docs/localize.md#colmap-baseline):
//  - on dnd's map (ColmapOnDndMap): the map bundle's database images, keypoints,
//    descriptors and points as a COLMAP model, the queries' RootSIFT, and the pairs
//    query x its top-k images of dnd's retrieval; COLMAP only matches (verified by
//    matches_importer) and registers. Isolates the pose estimation.
//  - COLMAP's own pipeline on the same database images and poses (ColmapOwnPipeline):
//    its SIFT (feature_extractor), its points (point_triangulator at the map's known
//    poses, so its model is in the map's metric frame and poses compare directly),
//    its retrieval (a vocabulary tree built on the database images,
//    vocab_tree_matcher), then image_registrator. What a COLMAP user would run.
// Both run CPU-only, intrinsics fixed. Timed per query: the query-side commands
// (whole processes over all queries, divided by their number: start-up and database
// loading included); the map-side commands are not timed.
#include <optional>
#include <vector>

#include <nlohmann/json.hpp>

#include "bench/common/bench_queries.h"
#include "core/features.h"
#include "core/fs.h"
#include "mapping/map_bundle.h"

namespace dnd::bench {

struct ColmapBaselineResult {
  std::vector<std::optional<Rigid3d>> est;  // per query, empty = not registered
  // Per query, the database images (MapBundle::images indices) COLMAP matched it
  // with: its retrieval's shortlist (unordered), for recall against the same ground
  // truth as dnd's. Empty for ColmapOnDndMap (dnd's shortlist).
  std::vector<std::vector<int>> shortlist;
  nlohmann::json json;  // accuracy, per query, ms per query and per command, settings
};

// image_registrator's acceptance of a pose: COLMAP's defaults (30 inliers, 25 %);
// dnd's localiser accepts 20 and 10 % (LocalizerOptions::min_inliers,
// min_inlier_ratio).
struct ColmapRegistrationOptions {
  int min_num_inliers = 30;        // Mapper.abs_pose_min_num_inliers
  double min_inlier_ratio = 0.25;  // Mapper.abs_pose_min_inlier_ratio
};

// `features` extract the queries (dnd's extractor, as the localiser runs it);
// `top_k` pairs per query from dnd's retrieval. The workspace is replaced.
ColmapBaselineResult ColmapOnDndMap(const MapBundle& map, const FeatureOptions& features, int top_k,
                                    const std::vector<BenchQuery>& queries, int threads, const fs::path& workspace,
                                    const ColmapRegistrationOptions& registration = {});

struct ColmapOwnOptions {
  int threads = 2;
  int vocab_tree_words = 4096;
  // vocab_tree_builder --max_num_images: database images whose descriptors train the
  // tree (-1 = all; more than the map has = all). Its k-means took 508 s for 120 images of 640x480 on the loaded
  // 2-core machine; the tree is map-side, untimed.
  int vocab_tree_train_images =
      -1;                      // vocab_tree_builder --num_visual_words (COLMAP's default 65536 is for 10^5+ images)
  int vocab_tree_images = 20;  // VocabTreeMatching.num_images: images matched per query (dnd: top 5, fallback 20)
  // SiftExtraction.max_num_features: dnd's budget (FeatureOptions::max_features); COLMAP's
  // default 8192 makes its CPU matching ~16x slower at 640x480.
  int max_num_features = 2000;
  ColmapRegistrationOptions registration;
};

// `mapping_dir` is the kapture the map was built from (DIR/mapping): its images are
// the map's database images, by name. The workspace is replaced. Throws InputError
// when a database image is missing there or COLMAP fails.
ColmapBaselineResult ColmapOwnPipeline(const MapBundle& map, const fs::path& mapping_dir,
                                       const std::vector<BenchQuery>& queries, const ColmapOwnOptions& options,
                                       const fs::path& workspace);

}  // namespace dnd::bench
