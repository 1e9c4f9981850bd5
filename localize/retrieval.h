#pragma once
// Global image retrieval for localisation: VLAD (Jegou et al., "Aggregating local
// descriptors into a compact image representation", CVPR 2010) over RootSIFT, with
// the refinements of Arandjelovic & Zisserman ("All about VLAD", CVPR 2013):
// signed square-root (power) normalisation, intra-normalisation per visual word,
// then PCA whitening (Jegou & Chum, ECCV 2012) learned on the database and a final
// L2 normalisation, so that similarity is a dot product (cosine). No learned
// weights are needed: the vocabulary (seeded k-means) and the PCA are learned from
// the map's own database images when the map is built.
//
// Whitening learned on the database itself overfits when the database is small
// (Jegou & Chum learn it on an independent set): on the synthetic `tiny` venue
// (40 images) it lowered the correct matches reachable through the top-5 from 1862
// to 1541, and PCA without whitening to 1790. So the PCA stage only runs from
// `pca_min_images` database images up; below, the raw intra-normalised VLAD is
// used (at 256 words x 128 = 32768 floats per image).
//
// The index is stored opaquely in MapBundle::retrieval_blob (retrieval.bin).
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "mapping/map_bundle.h"

namespace dnd {

struct RetrievalOptions {
  int vocabulary_size = 256;      // VLAD visual words (k-means centres)
  int max_training_descriptors = 100000;  // sampled (seeded) from all database images for k-means
  int kmeans_iterations = 20;     // Lloyd iterations (k-means++ seeding)
  // PCA output dimensions; clamped to (number of database images - 1) and to the raw
  // VLAD size (vocabulary_size * 128). 0 = keep the raw intra-normalised VLAD (no PCA).
  int pca_dims = 256;
  int pca_min_images = 1000;      // fewer database images: no PCA / whitening (see above)
  // The PCA is learned on at most this many database images, evenly spread over the
  // database's order (all of them up to this size): its N x N Gram matrix and its
  // eigendecomposition made the index build O(N^3) in a long run (issue 22 item 1).
  int max_pca_images = 2000;
  bool whiten = true;             // divide by sqrt(eigenvalue) after projecting
  // Regulariser added to every eigenvalue before whitening, as a fraction of the
  // largest one, so that near-zero components are not amplified into noise.
  double whitening_regularization = 0.05;
  uint64_t seed = 0;              // k-means sampling and seeding
  bool Check(std::string* why) const;
};

struct RetrievalMatch {
  int image_index = -1;  // index into the database (MapBundle::images order)
  double score = 0.0;    // cosine similarity in [-1, 1], higher is closer
};

// A global-descriptor index over the database images.
// Query and Describe are const and thread-safe.
class RetrievalIndex {
 public:
  virtual ~RetrievalIndex() = default;

  // An empty (untrained) VLAD index with these options. Throws InputError when
  // the options fail Check.
  static std::unique_ptr<RetrievalIndex> Create(const RetrievalOptions& options);
  // Reads an index written by Serialize. Throws InputError (naming `what`, e.g.
  // "MAP/retrieval.bin") when the blob is empty, truncated or of another version.
  static std::unique_ptr<RetrievalIndex> Deserialize(const std::vector<uint8_t>& blob,
                                                     const std::string& what);

  // Learns the vocabulary and the PCA from the database images' descriptors
  // (one N_i x 128 CV_8U RootSIFT matrix per image, as in MapImage::descriptors)
  // and indexes them, in this order (image_index = position). Images without
  // descriptors are indexed with a zero descriptor (never retrieved first).
  // Throws InputError when there are no images or no descriptors at all.
  virtual void Build(const std::vector<cv::Mat>& database_descriptors) = 0;

  // The global descriptor (unit L2 norm, or all zeros for no descriptors) of one
  // image's RootSIFT descriptors (N x 128, CV_8U).
  virtual std::vector<float> Describe(const cv::Mat& descriptors) const = 0;
  // The k most similar database images, best first (fewer when the database is
  // smaller than k).
  virtual std::vector<RetrievalMatch> Query(const cv::Mat& descriptors, int k) const = 0;

  // The k nearest visual words (vocabulary centres) of each row of `descriptors`
  // (N x 128 RootSIFT, CV_8U or CV_32F), nearest first: N x min(k, VocabularySize())
  // row-major. Lets callers compare only descriptors that share a word.
  virtual std::vector<int> NearestWords(const cv::Mat& descriptors, int k) const = 0;
  virtual int VocabularySize() const = 0;

  virtual int NumImages() const = 0;
  virtual int Dimensions() const = 0;  // length of a global descriptor
  virtual std::vector<uint8_t> Serialize() const = 0;
};

// Builds the index over map->images (their descriptors) and stores it in
// map->retrieval_blob; records the options in map->info["retrieval"]. Called by
// `dnd map` after the database images are final. Throws InputError when the map
// has no images or no descriptors.
void BuildRetrievalIndex(MapBundle* map, const RetrievalOptions& options = {});

// Loads the index stored in a map bundle. Throws InputError when the bundle has no
// retrieval index ("map bundle has no retrieval index; rebuild it with dnd map"),
// when it is damaged, or when it indexes a different number of images.
std::unique_ptr<RetrievalIndex> LoadRetrievalIndex(const MapBundle& map);

}  // namespace dnd
