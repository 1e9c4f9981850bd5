#pragma once
// The training step of the completion network on tensors (libtorch only, no
// OpenCV): the losses of losses.h over the multi-scale outputs, Adam (Kingma & Ba
// 2015) with the paper's betas, checkpoints and resume. The data loader
// (train_data.h) turns venue recordings into TrainBatch; this file knows nothing
// of files or images. Include from .cc files of depth/ only.
#include <cstdint>
#include <string>
#include <vector>

#include <torch/torch.h>

#include "core/fs.h"
#include "depth/network/completion_net.h"
#include "depth/network/losses.h"

namespace dnd {

// One batch at the network's internal resolution H x W (see losses.h for shapes).
struct TrainBatch {
  torch::Tensor image;         // Bx3xHxW target frames, RGB in [0,1]
  torch::Tensor sparse_depth;  // Bx1xHxW prior (map reprojection, person pixels removed), metres
  torch::Tensor person_ids;    // Bx1xHxW float, 0 = background, k = person instance k
  torch::Tensor K;             // Bx3x3 intrinsics at H x W
  torch::Tensor up_in_cam;     // Bx3 venue up axis in the target camera frame (unit)
  torch::Tensor floor_in_cam;  // Bx4 the map's floor (unit up, offset) in the target camera; undefined = none
  // Neighbour frames (the paper's t-1, t+1), all with the same B.
  std::vector<torch::Tensor> source_images;        // Bx3xHxW
  std::vector<torch::Tensor> source_sparse_depth;  // Bx1xHxW (the neighbour's own prior)
  std::vector<torch::Tensor> source_from_target;   // Bx4x4
  std::vector<torch::Tensor> flow_to_source;       // Bx2xHxW target pixel -> source pixel
  torch::Tensor gt_depth;      // Bx1xHxW, only for the supervised upper bound (0 = none)
};

struct TrainerOptions {
  LossOptions loss;
  double learning_rate = 1e-4;  // Adam, betas 0.9 / 0.999
  int64_t total_steps = 1000;   // the learning rate halves after half of them
  int num_scales = 4;           // outputs used in the losses (1..4, full resolution first)
  bool supervised = false;      // L1 to gt_depth instead of the self-supervised losses (upper bound)
  bool Check(std::string* why) const;
};

// Loss values of one step (weighted terms are what the optimiser sees).
struct LossTerms {
  double total = 0, depth = 0, photometric = 0, smoothness = 0, fsc = 0, nsc = 0, supervised = 0;
};

class Trainer {
 public:
  Trainer(const NetworkConfig& config, const TrainerOptions& options, uint64_t seed);
  // One optimisation step; returns the (unweighted) loss terms and their weighted total.
  LossTerms Step(const TrainBatch& batch);
  // Forward losses without an update (for tests and validation).
  LossTerms Evaluate(const TrainBatch& batch);

  // Checkpoint = <path> (weights), <path>.optim (Adam state), <path>.json (step, config).
  void SaveCheckpoint(const fs::path& path) const;
  // Throws InputError when the checkpoint is missing or of another architecture.
  void LoadCheckpoint(const fs::path& path);

  CompletionNet net() const { return net_; }
  int64_t step() const { return step_; }
  double learning_rate() const;

 private:
  torch::Tensor Losses(const TrainBatch& batch, LossTerms* terms);
  void UpdateLearningRate();

  NetworkConfig config_;
  TrainerOptions options_;
  CompletionNet net_;
  std::unique_ptr<torch::optim::Adam> optimizer_;
  int64_t step_ = 0;
};

}  // namespace dnd
