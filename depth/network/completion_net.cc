#include "depth/network/completion_net.h"

#include <cmath>
#include <future>
#include <string>

namespace dnd {
namespace nn = torch::nn;
namespace {

nn::Conv2d Conv(int in, int out, int kernel, int stride, bool bias = false) {
  return nn::Conv2d(nn::Conv2dOptions(in, out, kernel).stride(stride).padding(kernel / 2).bias(bias));
}

// conv + BN + ReLU.
nn::Sequential ConvBlock(int in, int out, int kernel, int stride) {
  return nn::Sequential(Conv(in, out, kernel, stride), nn::BatchNorm2d(out),
                        nn::ReLU(nn::ReLUOptions(true)));
}

// Decoder convolutions: no batch norm (as Monodepth2), ELU.
nn::Sequential DecoderConv(int in, int out) {
  return nn::Sequential(Conv(in, out, 3, 1, true), nn::ELU(nn::ELUOptions().inplace(true)));
}

torch::Tensor Upsample2x(const torch::Tensor& x, const torch::Tensor& like) {
  return torch::nn::functional::interpolate(
      x, torch::nn::functional::InterpolateFuncOptions()
             .size(std::vector<int64_t>{like.size(2), like.size(3)})
             .mode(torch::kNearest));
}

}  // namespace

ResidualBlockImpl::ResidualBlockImpl(int in_channels, int out_channels, int stride) {
  conv1 = register_module("conv1", Conv(in_channels, out_channels, 3, stride));
  bn1 = register_module("bn1", nn::BatchNorm2d(out_channels));
  conv2 = register_module("conv2", Conv(out_channels, out_channels, 3, 1));
  bn2 = register_module("bn2", nn::BatchNorm2d(out_channels));
  if (stride != 1 || in_channels != out_channels) {
    shortcut = register_module("shortcut", Conv(in_channels, out_channels, 1, stride));
    shortcut_bn = register_module("shortcut_bn", nn::BatchNorm2d(out_channels));
  }
}

torch::Tensor ResidualBlockImpl::forward(const torch::Tensor& x) {
  torch::Tensor y = torch::relu(bn1(conv1(x)));
  y = bn2(conv2(y));
  torch::Tensor s = shortcut ? shortcut_bn(shortcut(x)) : x;
  return torch::relu(y + s);
}

CompletionNetImpl::CompletionNetImpl(const NetworkConfig& cfg) : config(cfg) {
  const int w = cfg.width;
  // Channels at 1/2 (stem), 1/4, 1/8, 1/16, 1/32.
  const std::vector<int> ch = {w, w, 2 * w, 4 * w, 8 * w};

  stem = register_module("stem", Conv(3, w, 7, 2));
  stem_bn = register_module("stem_bn", nn::BatchNorm2d(w));
  for (int s = 0; s < 4; ++s) {
    nn::Sequential stage;
    const int in = ch[s], out = ch[s + 1];
    // Stage 0 follows the max-pool (already 1/4); the others halve resolution.
    for (int b = 0; b < cfg.blocks[s]; ++b)
      stage->push_back(ResidualBlock(b == 0 ? in : out, out, (b == 0 && s > 0) ? 2 : 1));
    stages.push_back(register_module("stage" + std::to_string(s), stage));
  }

  depth_conv1 = register_module("depth_conv1", ConvBlock(2, ch[0], 5, 2));
  depth_conv2 = register_module("depth_conv2", ConvBlock(ch[0], ch[1], 3, 2));
  for (int r = 0; r < 3; ++r)
    depth_res.push_back(register_module("depth_res" + std::to_string(r),
                                        ResidualBlock(ch[r + 1], ch[r + 2], 2)));

  // Decoder levels from 1/32 up to full: out channels per level.
  const std::vector<int> dec = {4 * w, 2 * w, w, w / 2 < 8 ? 8 : w / 2, w / 2 < 8 ? 8 : w / 2};
  // Skips at 1/16, 1/8, 1/4, 1/2 (encoder) and none at full resolution.
  const std::vector<int> skip = {ch[3], ch[2], ch[1], ch[0], 0};
  int in = ch[4];
  for (int l = 0; l < 5; ++l) {
    up_convs.push_back(register_module("up" + std::to_string(l), DecoderConv(in, dec[l])));
    fuse_convs.push_back(
        register_module("fuse" + std::to_string(l), DecoderConv(dec[l] + skip[l], dec[l])));
    in = dec[l];
  }
  // Heads after levels 1..4 (1/8, 1/4, 1/2, 1).
  for (int l = 1; l < 5; ++l) {
    auto head = Conv(dec[l], 1, 3, 1, true);
    // Zero-initialised heads: an untrained residual network returns the filled prior.
    if (cfg.output == "prior_residual") {
      torch::NoGradGuard no_grad;
      head->weight.zero_();
      head->bias.zero_();
    }
    heads.push_back(register_module("head" + std::to_string(l), head));
  }
}

torch::Tensor PushPullFill(const torch::Tensor& sparse_depth, double min_depth, double max_depth) {
  namespace F = torch::nn::functional;
  const torch::Tensor valid = (sparse_depth > 0).to(sparse_depth.dtype());
  // Pull: per level the weighted mean inverse depth of the 2x2 children and the
  // coverage (sum of child weights, saturated at 1), as Gortler et al.'s push-pull.
  std::vector<torch::Tensor> values = {valid / sparse_depth.clamp_min(1e-6)}, weights = {valid};
  while (values.back().size(2) > 1 && values.back().size(3) > 1) {
    const torch::Tensor w = weights.back();
    const torch::Tensor s = torch::avg_pool2d(w * values.back(), 2, 2, 0, true) * 4.0;
    const torch::Tensor ws = torch::avg_pool2d(w, 2, 2, 0, true) * 4.0;
    values.push_back(s / ws.clamp_min(1e-12));
    weights.push_back(ws.clamp_max(1.0));
  }
  const double fallback = 1.0 / std::sqrt(min_depth * max_depth);
  torch::Tensor est =
      torch::where(weights.back() > 0, values.back(), torch::full_like(values.back(), fallback));
  // Push: coarse estimates fill what finer levels do not cover.
  for (int l = int(values.size()) - 2; l >= 0; --l) {
    const torch::Tensor up = F::interpolate(
        est, F::InterpolateFuncOptions()
                 .size(std::vector<int64_t>{values[l].size(2), values[l].size(3)})
                 .mode(torch::kBilinear)
                 .align_corners(false));
    est = weights[l] * values[l] + (1 - weights[l]) * up;
  }
  return (1.0 / est.clamp_min(1e-6)).clamp(min_depth, max_depth);
}

torch::Tensor DepthFromLogits(const torch::Tensor& logits, double min_depth, double max_depth) {
  const double lo = std::log(min_depth), hi = std::log(max_depth);
  return torch::exp(lo + (hi - lo) * torch::sigmoid(logits));
}

std::vector<torch::Tensor> CompletionNetImpl::forward(const torch::Tensor& rgb, const torch::Tensor& sparse_depth,
                                                      bool all_scales, TaskThreads* depth_thread) {
  // The depth branch: its features at 1/2 .. 1/32 (0..4) and the prior's fill (5),
  // handed over one by one, so that the RGB encoder can start on each as it comes:
  // here after each other, or with `depth_thread` beside the RGB encoder.
  std::vector<std::promise<torch::Tensor>> promised(6);
  std::vector<std::future<torch::Tensor>> arriving;
  for (auto& p : promised) arriving.push_back(p.get_future());
  auto depth_branch = [&] {
    int next = 0;
    auto emit = [&](const torch::Tensor& t) { promised[next++].set_value(t); };
    try {
      // Inputs normalised: depth / max_depth with its validity mask.
      const torch::Tensor valid = (sparse_depth > 0).to(sparse_depth.dtype());
      torch::Tensor d = depth_conv1->forward(torch::cat({sparse_depth / config.max_depth, valid}, 1));  // 1/2
      emit(d);
      d = depth_conv2->forward(d);  // 1/4
      emit(d);
      for (int r = 0; r < 3; ++r) {  // 1/8, 1/16, 1/32
        d = depth_res[r]->forward(d);
        emit(d);
      }
      emit(config.output == "prior_residual" ? PushPullFill(sparse_depth, config.min_depth, config.max_depth)
                                             : torch::Tensor());
    } catch (...) {
      for (; next < 6; ++next) promised[next].set_exception(std::current_exception());
    }
  };
  std::future<void> branch_done;
  // The branch's task reads this frame's locals: it must end before they go.
  struct WaitForBranch {
    std::future<void>* done;
    ~WaitForBranch() {
      if (done->valid()) done->wait();
    }
  } wait_for_branch{&branch_done};
  if (depth_thread) {
    const bool grad = torch::GradMode::is_enabled();
    branch_done = depth_thread->Run([&, grad] {
      torch::AutoGradMode mode(grad);  // grad mode is per thread
      depth_branch();
    });
  } else {
    depth_branch();
  }
  auto depth_feature = [&](int k) { return arriving[k].get(); };

  std::vector<torch::Tensor> feats;  // encoder features at 1/2 .. 1/32
  torch::Tensor x = torch::relu(stem_bn(stem(rgb - 0.45)));
  x = x + depth_feature(0);
  feats.push_back(x);
  x = torch::max_pool2d(x, 3, 2, 1);
  x = stages[0]->forward(x) + depth_feature(1);
  feats.push_back(x);
  x = stages[1]->forward(x) + depth_feature(2);
  feats.push_back(x);
  x = stages[2]->forward(x) + depth_feature(3);
  feats.push_back(x);
  x = stages[3]->forward(x) + depth_feature(4);

  const torch::Tensor fill = depth_feature(5);
  auto head_depth = [&](const torch::Tensor& logits) {
    if (config.output == "log_depth") return DepthFromLogits(logits, config.min_depth, config.max_depth);
    const torch::Tensor f = logits.size(2) == fill.size(2)
                                ? fill
                                : torch::nn::functional::interpolate(
                                      fill, torch::nn::functional::InterpolateFuncOptions()
                                                .size(std::vector<int64_t>{logits.size(2), logits.size(3)})
                                                .mode(torch::kArea));
    return (f * torch::exp(config.residual_range * torch::tanh(logits))).clamp(config.min_depth, config.max_depth);
  };
  std::vector<torch::Tensor> outputs;  // coarse to fine, reversed below
  for (int l = 0; l < 5; ++l) {
    x = up_convs[l]->forward(x);
    torch::Tensor target = l < 4 ? feats[3 - l] : rgb;
    x = Upsample2x(x, target);
    if (l < 4) x = torch::cat({x, feats[3 - l]}, 1);
    x = fuse_convs[l]->forward(x);
    if (l == 4 || (l >= 1 && all_scales)) outputs.push_back(head_depth(heads[l - 1]->forward(x)));
  }
  std::reverse(outputs.begin(), outputs.end());
  return outputs;
}

}  // namespace dnd
