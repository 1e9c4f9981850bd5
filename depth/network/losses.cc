#include "depth/network/losses.h"

#include <cmath>

namespace dnd {
namespace F = torch::nn::functional;
namespace {

// Pixel grid [u, v, 1] as 1x3xHxW.
torch::Tensor PixelGrid(int64_t h, int64_t w, const torch::TensorOptions& opts) {
  auto v = torch::arange(h, opts).view({h, 1}).expand({h, w});
  auto u = torch::arange(w, opts).view({1, w}).expand({h, w});
  return torch::stack({u, v, torch::ones({h, w}, opts)}, 0).unsqueeze(0);
}

// Pixels (Bx2xHxW) -> grid_sample coordinates (BxHxWx2) with align_corners = true,
// which matches the OpenCV convention (pixel 0 and W-1 are the extreme centres).
torch::Tensor NormalisedGrid(const torch::Tensor& pix) {
  const int64_t h = pix.size(2), w = pix.size(3);
  auto x = pix.select(1, 0) / double(w - 1) * 2.0 - 1.0;
  auto y = pix.select(1, 1) / double(h - 1) * 2.0 - 1.0;
  return torch::stack({x, y}, -1);
}

torch::Tensor Sample(const torch::Tensor& source, const torch::Tensor& pix, torch::Tensor* valid) {
  const int64_t h = pix.size(2), w = pix.size(3);
  auto grid = NormalisedGrid(pix);
  if (valid) {
    auto u = pix.select(1, 0), v = pix.select(1, 1);
    *valid = ((u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)).unsqueeze(1).to(source.dtype());
  }
  return F::grid_sample(source, grid,
                        F::GridSampleFuncOptions().mode(torch::kBilinear).padding_mode(torch::kBorder).align_corners(true));
}

torch::Tensor SafeMean(const torch::Tensor& values, const torch::Tensor& mask) {
  auto n = mask.sum();
  return (values * mask).sum() / n.clamp_min(1.0);
}

torch::Tensor Median(const torch::Tensor& values) {
  return std::get<0>(values.median(0));
}

}  // namespace

torch::Tensor BackprojectDepth(const torch::Tensor& depth, const torch::Tensor& K) {
  const int64_t b = depth.size(0), h = depth.size(2), w = depth.size(3);
  auto grid = PixelGrid(h, w, depth.options()).view({1, 3, h * w}).expand({b, 3, h * w});
  auto rays = torch::matmul(torch::inverse(K), grid);  // Bx3xHW
  return (rays * depth.view({b, 1, h * w})).view({b, 3, h, w});
}

torch::Tensor WarpToTarget(const torch::Tensor& source, const torch::Tensor& target_depth,
                           const torch::Tensor& K, const torch::Tensor& source_from_target,
                           torch::Tensor* valid) {
  const int64_t b = target_depth.size(0), h = target_depth.size(2), w = target_depth.size(3);
  auto points = BackprojectDepth(target_depth, K).view({b, 3, h * w});
  auto R = source_from_target.slice(1, 0, 3).slice(2, 0, 3);
  auto t = source_from_target.slice(1, 0, 3).slice(2, 3, 4);
  auto in_source = torch::matmul(R, points) + t;
  auto proj = torch::matmul(K, in_source);
  auto z = proj.select(1, 2).unsqueeze(1);
  auto pix = (proj.slice(1, 0, 2) / z.clamp_min(1e-6)).view({b, 2, h, w});
  torch::Tensor inside;
  auto warped = Sample(source, pix, &inside);
  if (valid) *valid = inside * (z.view({b, 1, h, w}) > 1e-3).to(source.dtype());
  return warped;
}

torch::Tensor WarpByFlow(const torch::Tensor& source, const torch::Tensor& flow, torch::Tensor* valid) {
  const int64_t h = flow.size(2), w = flow.size(3);
  auto base = PixelGrid(h, w, flow.options()).slice(1, 0, 2);
  return Sample(source, base + flow, valid);
}

torch::Tensor Ssim(const torch::Tensor& x, const torch::Tensor& y) {
  const double c1 = 0.01 * 0.01, c2 = 0.03 * 0.03;
  auto pad = [](const torch::Tensor& t) {
    return F::pad(t, F::PadFuncOptions({1, 1, 1, 1}).mode(torch::kReflect));
  };
  auto pool = [](const torch::Tensor& t) { return torch::avg_pool2d(t, 3, 1); };
  auto xp = pad(x), yp = pad(y);
  auto mu_x = pool(xp), mu_y = pool(yp);
  auto sigma_x = pool(xp * xp) - mu_x * mu_x;
  auto sigma_y = pool(yp * yp) - mu_y * mu_y;
  auto sigma_xy = pool(xp * yp) - mu_x * mu_y;
  auto num = (2 * mu_x * mu_y + c1) * (2 * sigma_xy + c2);
  auto den = (mu_x * mu_x + mu_y * mu_y + c1) * (sigma_x + sigma_y + c2);
  return num / den;
}

torch::Tensor PhotometricError(const torch::Tensor& x, const torch::Tensor& y, double alpha) {
  auto l1 = (x - y).abs().mean(1, true);
  auto ssim = ((1 - Ssim(x, y)) / 2).clamp(0, 1).mean(1, true);
  return alpha * ssim + (1 - alpha) * l1;
}

torch::Tensor SparseDepthLoss(const torch::Tensor& depth, const torch::Tensor& prior,
                              const torch::Tensor& weight_mask) {
  auto mask = (prior > 0).to(depth.dtype()) * weight_mask;
  return SafeMean((depth - prior).abs(), mask);
}

torch::Tensor PhotometricLoss(const torch::Tensor& target, const std::vector<torch::Tensor>& sources,
                              const std::vector<torch::Tensor>& source_from_target,
                              const torch::Tensor& depth, const torch::Tensor& K,
                              const torch::Tensor& person_ids, double alpha) {
  std::vector<torch::Tensor> warped_errors, identity_errors;
  torch::Tensor any_valid = torch::zeros_like(depth);
  for (size_t i = 0; i < sources.size(); ++i) {
    torch::Tensor valid;
    auto warped = WarpToTarget(sources[i], depth, K, source_from_target[i], &valid);
    // Out-of-view pixels cannot explain the target: a large error keeps them out of the minimum.
    warped_errors.push_back(PhotometricError(warped, target, alpha) * valid + 10.0 * (1 - valid));
    identity_errors.push_back(PhotometricError(sources[i], target, alpha));
    any_valid = torch::max(any_valid, valid);
  }
  auto warped_min = std::get<0>(torch::cat(warped_errors, 1).min(1, true));
  auto identity_min = std::get<0>(torch::cat(identity_errors, 1).min(1, true));
  // Auto-mask (Monodepth2): keep pixels where warping beats not warping; a tiny
  // offset breaks ties on textureless regions deterministically.
  auto keep = (warped_min < identity_min + 1e-5).to(depth.dtype()) * any_valid *
              (person_ids <= 0).to(depth.dtype());
  return SafeMean(warped_min, keep);
}

torch::Tensor SmoothnessLoss(const torch::Tensor& depth, const torch::Tensor& image) {
  auto disp = 1.0 / depth;
  auto norm = disp / (disp.mean({2, 3}, true) + 1e-7);
  auto grad_dx = (norm.slice(3, 0, -1) - norm.slice(3, 1)).abs();
  auto grad_dy = (norm.slice(2, 0, -1) - norm.slice(2, 1)).abs();
  auto img_dx = (image.slice(3, 0, -1) - image.slice(3, 1)).abs().mean(1, true);
  auto img_dy = (image.slice(2, 0, -1) - image.slice(2, 1)).abs().mean(1, true);
  return (grad_dx * torch::exp(-img_dx)).mean() + (grad_dy * torch::exp(-img_dy)).mean();
}

torch::Tensor NormalsFromDepth(const torch::Tensor& depth, const torch::Tensor& K) {
  auto p = BackprojectDepth(depth, K);
  // Replicate the last column/row so that every pixel has a right and lower neighbour.
  auto pr = F::pad(p, F::PadFuncOptions({0, 1, 0, 1}).mode(torch::kReplicate));
  auto dx = pr.slice(3, 1).slice(2, 0, -1) - pr.slice(3, 0, -1).slice(2, 0, -1);
  auto dy = pr.slice(2, 1).slice(3, 0, -1) - pr.slice(2, 0, -1).slice(3, 0, -1);
  // The border row/column has a zero difference: borrow the inner neighbour's.
  const int64_t h = depth.size(2), w = depth.size(3);
  dx.select(3, w - 1).copy_(dx.select(3, w - 2));
  dy.select(2, h - 1).copy_(dy.select(2, h - 2));
  auto n = torch::cross(dx, dy, 1);
  n = n / n.norm(2, 1, true).clamp_min(1e-9);
  // Orient towards the camera: n . point < 0.
  auto sign = torch::where((n * p).sum(1, true) > 0, -torch::ones_like(depth), torch::ones_like(depth));
  return n * sign;
}

torch::Tensor FscLoss(const torch::Tensor& depth, const torch::Tensor& source_depth,
                      const torch::Tensor& flow, const torch::Tensor& image,
                      const torch::Tensor& source_image, const torch::Tensor& person_ids,
                      const LossOptions& options) {
  torch::Tensor valid;
  auto warped_depth = WarpByFlow(source_depth, flow, &valid);
  auto warped_image = WarpByFlow(source_image, flow, nullptr);
  auto flow_ok = ((warped_image - image).abs().mean(1, true) < options.flow_max_photo_error) & (valid > 0);
  torch::Tensor total = torch::zeros({}, depth.options());
  int count = 0;
  for (int64_t b = 0; b < depth.size(0); ++b) {
    auto ids_b = person_ids[b][0];
    auto ids = std::get<0>(at::_unique(ids_b.flatten()));
    auto ids_acc = ids.to(torch::kFloat);
    for (int64_t i = 0; i < ids.size(0); ++i) {
      const float id = ids_acc[i].item<float>();
      if (id <= 0) continue;
      auto m = (ids_b == id) & flow_ok[b][0];
      if (m.sum().item<int64_t>() < options.min_instance_pixels) continue;
      auto d = depth[b][0].masked_select(m);
      auto ds = warped_depth[b][0].masked_select(m);
      auto med = Median(d).detach().clamp_min(1e-6);
      auto med_s = Median(ds).detach().clamp_min(1e-6);
      total = total + (d / med - ds / med_s).abs().mean();
      ++count;
    }
  }
  return count ? total / count : total;
}

torch::Tensor NscLoss(const torch::Tensor& depth, const torch::Tensor& K,
                      const torch::Tensor& up_in_cam, const torch::Tensor& person_ids,
                      const LossOptions& options, const torch::Tensor& floor_in_cam) {
  const int64_t h = depth.size(2), w = depth.size(3);
  const bool given_floor = floor_in_cam.defined();
  torch::Tensor points, normals;
  if (!given_floor) {
    points = BackprojectDepth(depth, K).detach();
    normals = NormalsFromDepth(depth.detach(), K);
  }
  auto Kinv = torch::inverse(K);
  const double cos_max = std::cos(options.ground_max_angle_deg * M_PI / 180.0);
  torch::Tensor total = torch::zeros({}, depth.options());
  int count = 0;
  for (int64_t b = 0; b < depth.size(0); ++b) {
    torch::Tensor up, d;
    if (given_floor) {
      up = floor_in_cam[b].slice(0, 0, 3);
      d = floor_in_cam[b][3];
    } else {
      up = up_in_cam[b];
      auto cosang = (normals[b] * up.view({3, 1, 1})).sum(0);
      auto ground = (cosang > cos_max) & (person_ids[b][0] <= 0);
      if (ground.sum().item<int64_t>() < options.ground_min_pixels) continue;
      auto heights = (points[b] * up.view({3, 1, 1})).sum(0).masked_select(ground);
      d = -Median(heights);  // plane up . X + d = 0
    }
    auto ids_b = person_ids[b][0];
    auto ids = std::get<0>(at::_unique(ids_b.flatten())).to(torch::kFloat);
    auto rows = torch::arange(h, depth.options()).view({h, 1}).expand({h, w});
    auto cols = torch::arange(w, depth.options()).view({1, w}).expand({h, w});
    for (int64_t i = 0; i < ids.size(0); ++i) {
      const float id = ids[i].item<float>();
      if (id <= 0) continue;
      auto m = ids_b == id;
      if (m.sum().item<int64_t>() < options.min_instance_pixels) continue;
      const int64_t lowest = static_cast<int64_t>(rows.masked_select(m).max().item<float>());
      if (lowest >= h - 1) continue;  // the contact is outside the image
      auto bottom = m & (rows > float(lowest - options.contact_rows));
      // Occluded from below: another person's mask right under the lowest pixels.
      auto below = ids_b.slice(0, lowest + 1, std::min(h, lowest + 3));
      auto bottom_cols = m[lowest].view({1, w}).expand_as(below);
      if (((below > 0) & (below != id) & bottom_cols).any().item<bool>()) continue;
      auto u = cols.masked_select(bottom).mean();
      auto v = rows.masked_select(bottom).mean();
      auto pix = torch::stack({u, v, torch::ones({}, depth.options())}).view({3, 1});
      auto ray = torch::matmul(Kinv[b], pix).view({3});  // z = 1
      auto denom = (ray * up).sum();
      // The ray must descend towards the floor (up . ray < 0 for a floor below).
      if (denom.item<float>() > -1e-4) continue;
      auto contact = (-d / denom).detach();
      if (contact.item<float>() <= 0) continue;
      total = total + (depth[b][0].masked_select(m) - contact).abs().mean();
      ++count;
    }
  }
  return count ? total / count : total;
}

}  // namespace dnd
