#pragma once
// People in the query image, from the image alone: the learned occluder source
// (`--masks learned`, the default). The DnD paper removes prior points inside Mask
// R-CNN masks; our segmenter is a small U-Net trained from scratch on the person
// masks of venue recordings (`dnd train-segmenter`, docs/training.md). No libtorch
// type appears here.
#include <memory>
#include <string>

#include <opencv2/core.hpp>

#include "core/fs.h"
#include "depth/people/people_options.h"

namespace dnd {

inline constexpr double kDefaultPersonThreshold = 0.5;

struct PersonSegmenterOptions {
  std::string model_path;     // .pt (+ .json beside it); empty = the shipped default
  // Probability above which a pixel is a person; 0 = the model's own (its JSON's
  // "person_threshold", else kDefaultPersonThreshold). Venue segmenters are written
  // with a lower one than the shipped model (docs/training.md, "Venue segmenter").
  double threshold = 0;
  // A person needs at least one pixel above this; below it and above `threshold`,
  // pixels count only where they connect to such a pixel. Equal to or under
  // `threshold`: plain thresholding.
  double seed_threshold = kDefaultPersonThreshold;
  double boundary_threshold = 0.3;  // above it, a person pixel lies between two people (0.5: F 0.55, 0.3: 0.50 on tiny seed 7)
  // Smaller instances (a fraction of the image's area; 12 px at 320 x 240) are
  // dropped (speckle).
  double min_blob_area = 12 / kReferenceImageArea;
  // Instances grow by this many pixels into the background around them: the
  // thresholded masks lie about a pixel inside the silhouettes, and a missed person
  // pixel gets the background's depth (1 px: F 0.355 -> 0.338 on tiny seed 7, 0.319
  // -> 0.301 on seed 1, F+B unchanged; 2 px: no further gain, F+B 0.004 worse).
  int grow_pixels = 1;
  bool Check(std::string* why) const;
};

// Per pixel, CV_32F in [0, 1] of the image's size: that it shows a person, and that
// it lies on the boundary between two people who overlap in the image. Models with
// a scale output also give `head_width`: CV_32F pixels, the head width of the
// person a pixel shows (meaningful on person pixels; empty for other models).
struct PersonProbabilities {
  cv::Mat person, boundary, head_width;
};

// Person instances (CV_16U, 0 = background): the person pixels off the boundaries
// split into 4-connected cores; every other person pixel joins the core it reaches
// first within the person mask (a flood fill); person blobs without a core are one
// instance each; instances under min_blob_area are dropped; the rest grow by
// grow_pixels. Throws InputError on mismatched inputs.
cv::Mat InstancesFromProbabilities(const PersonProbabilities& probabilities, const PersonSegmenterOptions& options);

class PersonSegmenter {
 public:
  virtual ~PersonSegmenter() = default;
  // `bgr`: CV_8UC3. Safe to call from several threads. Throws InputError on a
  // wrong image type.
  virtual PersonProbabilities Predict(const cv::Mat& bgr) const = 0;
  // InstancesFromProbabilities(Predict(bgr), options()).
  cv::Mat Instances(const cv::Mat& bgr) const;
  // True when Predict fills head_width.
  virtual bool HasHeadWidth() const = 0;
  const PersonSegmenterOptions& options() const { return options_; }
  const fs::path& model_path() const { return model_path_; }

  // Loads the model; throws InputError naming the file when it is missing or does
  // not fit its JSON.
  static std::unique_ptr<PersonSegmenter> Load(const PersonSegmenterOptions& options);

 protected:
  PersonSegmenterOptions options_;
  fs::path model_path_;
};

// The shipped segmenter: $DND_SEGMENTER, else models/person_segmenter.pt in the
// source tree or next to (or above) the executable.
fs::path DefaultSegmenterPath();
// A map bundle's own segmenter, fine-tuned on its recording's people by dnd map:
// <map>/person_segmenter.pt (+ .json). Query paths use it for that map when no
// segmenter is given.
inline constexpr const char* kVenueSegmenterFile = "person_segmenter.pt";
// <map_dir>/kVenueSegmenterFile when it exists, else empty.
std::string VenueSegmenterPath(const fs::path& map_dir);

// Intersection over union of two binary masks (non-zero = person), and the
// precision / recall of `predicted` against `truth`, summed over frames by the caller.
struct MaskOverlap {
  int64_t intersection = 0, predicted = 0, truth = 0;
  void Add(const cv::Mat& predicted_mask, const cv::Mat& truth_mask);  // throws InputError on size mismatch
  double Iou() const;
  double Precision() const;
  double Recall() const;
};

}  // namespace dnd
