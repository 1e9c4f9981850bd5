#pragma once
// COLMAP 3.8 (Schoenberger & Frahm, "Structure-from-Motion Revisited", CVPR 2016)
// driven as a subprocess: headless (QT_QPA_PLATFORM=offscreen), CPU only, its log
// captured per command in the workspace and its tail surfaced when it fails.
// dnd's own RootSIFT features are imported into COLMAP's database, so the map's
// keypoints are exactly the ones COLMAP triangulates.
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/fs.h"
#include "core/rigid3.h"

namespace dnd {

struct ColmapDriverOptions {
  std::string binary = "colmap";  // executable, looked up on PATH
  int threads = 0;                // COLMAP's num_threads (0 = all cores)
  int log_tail_lines = 20;        // lines of COLMAP's log quoted in a failure
  bool Check(std::string* why) const;
};

struct ColmapDatabaseCamera {
  uint32_t camera_id = 0;
  Camera camera;  // dnd pixel convention; PINHOLE-family models only in practice
};

struct ColmapDatabaseImage {
  uint32_t image_id = 0;
  uint32_t camera_id = 0;
  std::string name;
  std::vector<cv::KeyPoint> keypoints;  // dnd pixel convention, in the database camera
  cv::Mat descriptors;                  // N x 128 CV_8U (COLMAP's uint8 SIFT scale)
};

class ColmapDriver {
 public:
  // `workspace` is created if needed; logs go to workspace/logs/<command>.log.
  ColmapDriver(const ColmapDriverOptions& options, fs::path workspace);

  // Runs `colmap <command> --key value ...`. Throws InputError naming the command,
  // its exit status and the tail of its log when it fails or cannot be started.
  void Run(const std::string& command, const std::vector<std::pair<std::string, std::string>>& args) const;

  // Creates a COLMAP database (schema by `colmap database_creator`) holding these
  // cameras, images, keypoints (COLMAP convention: + 0.5 px, written here) and
  // descriptors.
  void CreateDatabase(const fs::path& database, const std::vector<ColmapDatabaseCamera>& cameras,
                      const std::vector<ColmapDatabaseImage>& images) const;

  const fs::path& workspace() const { return workspace_; }
  std::string NumThreadsArg() const;  // "-1" for all cores

 private:
  ColmapDriverOptions options_;
  fs::path workspace_;
};

// Image ids by name in a COLMAP database, e.g. after feature_extractor gave the
// images theirs (an input model for point_triangulator or image_registrator must
// use the database's ids). Throws InputError naming the database when it cannot be
// read.
std::map<std::string, uint32_t> ReadColmapImageIds(const fs::path& database);

// The image pairs a matcher tried in a COLMAP database (its two_view_geometries
// table: for vocab_tree_matcher, the shortlist its retrieval gave), with the
// inlier matches their geometric verification kept (0 = not verified). Throws
// InputError naming the database when it cannot be read.
struct ColmapPair {
  uint32_t image_id1 = 0, image_id2 = 0;  // image_id1 < image_id2
  int inliers = 0;
};
std::vector<ColmapPair> ReadColmapPairs(const fs::path& database);

// COLMAP's pair id (Database::ImagePairToPairId: 2147483647 * smaller id + larger
// id) back to the two image ids, smaller first.
std::pair<uint32_t, uint32_t> ColmapImageIdsFromPairId(uint64_t pair_id);

// Writes a COLMAP match list ("name_a name_b" per line) for matches_importer.
void WriteColmapPairs(const fs::path& path, const std::vector<std::string>& names,
                      const std::vector<std::pair<int, int>>& pairs);

}  // namespace dnd
