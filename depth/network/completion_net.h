#pragma once
// The RGB + sparse-depth completion network (DnD, Jung et al. ICCV 2021, §3.2):
// an RGB encoder in the ResNet layout (He et al. CVPR 2016), a depth encoder of
// 2 conv blocks + 3 residual blocks over [sparse depth / max_depth, validity mask]
// whose features are added to the RGB encoder's at each of its five scales, and a
// decoder with skip connections and multi-scale outputs (as Monodepth2, Godard et
// al. ICCV 2019). libtorch-only: include from .cc files of depth/ only.
#include <vector>

#include <torch/torch.h>

#include "core/task_threads.h"
#include "depth/network/network_config.h"

namespace dnd {

// Two 3x3 convolutions with batch norm and an identity (or 1x1 projection) shortcut.
struct ResidualBlockImpl : torch::nn::Module {
  ResidualBlockImpl(int in_channels, int out_channels, int stride);
  torch::Tensor forward(const torch::Tensor& x);
  torch::nn::Conv2d conv1{nullptr}, conv2{nullptr}, shortcut{nullptr};
  torch::nn::BatchNorm2d bn1{nullptr}, bn2{nullptr}, shortcut_bn{nullptr};
};
TORCH_MODULE(ResidualBlock);

struct CompletionNetImpl : torch::nn::Module {
  explicit CompletionNetImpl(const NetworkConfig& config);

  // rgb: Bx3xHxW in [0,1]; sparse_depth: Bx1xHxW metres (0 = no prior); H, W
  // multiples of 8. Returns depth in metres, Bx1xhxw, at scales 1, 1/2, 1/4, 1/8
  // (index 0 = full resolution), in [min_depth, max_depth]. With output
  // "prior_residual" each is PushPullFill(prior) * exp(range * tanh(logits)).
  // Without all_scales only the full-resolution one (inference: the coarse heads
  // serve the losses alone). With `depth_thread`, the depth encoder and the prior's
  // fill run there while this thread runs the RGB encoder (the same result; at
  // inference, where one thread per network leaves the second core idle).
  std::vector<torch::Tensor> forward(const torch::Tensor& rgb, const torch::Tensor& sparse_depth,
                                     bool all_scales = true, TaskThreads* depth_thread = nullptr);

  NetworkConfig config;
  // RGB encoder.
  torch::nn::Conv2d stem{nullptr};
  torch::nn::BatchNorm2d stem_bn{nullptr};
  std::vector<torch::nn::Sequential> stages;
  // Depth encoder: 2 conv blocks (1/2, 1/4) then 3 residual blocks (1/8, 1/16, 1/32).
  torch::nn::Sequential depth_conv1{nullptr}, depth_conv2{nullptr};
  std::vector<ResidualBlock> depth_res;
  // Decoder: per level an up-convolution and a fusion convolution after the skip.
  std::vector<torch::nn::Sequential> up_convs, fuse_convs;
  std::vector<torch::nn::Conv2d> heads;  // 1-channel logits at 1/8, 1/4, 1/2, 1
};
TORCH_MODULE(CompletionNet);

// Dense, parameter-free fill of a sparse depth map (Bx1xHxW, 0 = none): a
// push-pull pyramid of valid-weighted mean inverse depth (Gortler et al. 1996),
// coarse levels bilinearly upsampled into the holes of finer ones. Pixels with a
// prior keep it; an image without any prior gets sqrt(min_depth * max_depth).
torch::Tensor PushPullFill(const torch::Tensor& sparse_depth, double min_depth, double max_depth);

// Depth in metres from the head's logits: log-depth mapped through a sigmoid onto
// [log min, log max] (bounded, scale-uniform).
torch::Tensor DepthFromLogits(const torch::Tensor& logits, double min_depth, double max_depth);

}  // namespace dnd
