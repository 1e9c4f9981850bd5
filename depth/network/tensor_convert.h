#pragma once
// cv::Mat <-> torch::Tensor for the network's inputs and outputs (copies, so the
// tensor owns its memory). Include from .cc files of depth/ only.
#include <opencv2/core.hpp>
#include <torch/torch.h>

namespace dnd {

// CV_32FC(C) H x W -> 1 x C x H x W float tensor.
inline torch::Tensor TensorFromMat(const cv::Mat& mat) {
  cv::Mat m = mat.isContinuous() ? mat : mat.clone();
  if (m.depth() != CV_32F) m.convertTo(m, CV_32F);
  const int c = m.channels();
  auto t = torch::from_blob(m.data, {1, m.rows, m.cols, c}, torch::kFloat).clone();
  return t.permute({0, 3, 1, 2}).contiguous();
}

// 1 x 1 x H x W (or H x W) float tensor -> CV_32F H x W.
inline cv::Mat MatFromTensor(const torch::Tensor& tensor) {
  auto t = tensor.detach().to(torch::kFloat).contiguous();
  const int64_t h = t.size(t.dim() - 2), w = t.size(t.dim() - 1);
  cv::Mat out(int(h), int(w), CV_32F);
  std::memcpy(out.data, t.data_ptr<float>(), sizeof(float) * h * w);
  return out;
}

}  // namespace dnd
