#pragma once
// The person segmenter: a small U-Net (Ronneberger et al. 2015) from an RGB image
// to per-pixel person logits. It finds the occluders at query time, where the
// map-appearance test merges neighbouring people and misses those standing in
// front of unmapped background (docs/depth_baselines.md); the DnD paper used Mask
// R-CNN, for which no offline weights exist here, so it is trained from scratch on
// the venue recordings' person masks (`dnd train-segmenter`). Instances matter:
// the ground-contact model needs each person's own feet (with the GT instances it
// reaches F AbsRel 0.14 on tiny seed 7, with the same masks merged into one blob 0.61).
// libtorch-only: include from .cc files of depth/ only.
#include <string>

#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "core/fs.h"

namespace dnd {

struct SegmenterConfig {
  int width = 16;           // channels at full resolution; x2 per level up to 8 x width
  int levels = 4;           // down-samplings (1/2 ... 1/16)
  int input_width = 320;    // pixels: frames are resized to this internally
  int input_height = 240;
  // A third output: per person pixel, log(head width / image width) of the person
  // it shows, learned from the masks' visible heads. It gives the depth of people
  // whose feet are hidden, also where instances merge (ground_contact.h).
  bool scale_output = false;
  int Outputs() const { return scale_output ? 3 : 2; }
  bool Check(std::string* why) const;
  nlohmann::json ToJson() const;
  // Throws InputError naming `file` when a key is missing, has the wrong type or
  // the format tag is not a segmenter's.
  static SegmenterConfig FromJson(const nlohmann::json& json, const std::string& file);
};

inline constexpr const char* kSegmenterFormat = "dnd-person-segmenter";
inline constexpr int kSegmenterFormatVersion = 1;

struct PersonSegmenterNetImpl : torch::nn::Module {
  explicit PersonSegmenterNetImpl(const SegmenterConfig& config);
  // rgb: Bx3xHxW in [0,1] (H, W multiples of 2^levels). Returns BxOutputs()xHxW:
  // channel 0 = person logit, channel 1 = logit of the boundary between two people
  // (pixels within 2 px of another person's pixels), which splits people who
  // overlap in the image into instances (Chen et al., DCAN, CVPR 2016); channel 2
  // (scale_output) = log(head width / image width), meaningful on person pixels.
  torch::Tensor forward(const torch::Tensor& rgb);

  SegmenterConfig config;
  std::vector<torch::nn::Sequential> down, up;
  torch::nn::Conv2d head{nullptr};
};
TORCH_MODULE(PersonSegmenterNet);

// M.pt (weights) + M.json (architecture and training provenance in `extra`),
// written atomically.
void SavePersonSegmenter(PersonSegmenterNet net, const fs::path& model_path,
                         const nlohmann::json& extra = nlohmann::json::object());
// Throws InputError naming the file when either is missing, malformed, of another
// format, or the weights do not fit the architecture. Returns the net in eval mode.
PersonSegmenterNet LoadPersonSegmenter(const fs::path& model_path);

// Copies every parameter and buffer of `from` into `to` (architectures equal up to
// the number of outputs; the head's shared output channels are copied). Throws
// InputError when they differ otherwise.
void CopySegmenterWeights(PersonSegmenterNet from, PersonSegmenterNet to);

}  // namespace dnd
