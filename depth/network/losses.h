#pragma once
// Self-supervised training losses of the completion network (DESIGN.md §6; DnD,
// Jung et al. ICCV 2021, §3.3), on tensors only (libtorch, no OpenCV), so that a
// machine with only PyTorch's C++ library can build and test them.
//
// Shapes: B batch, H x W pixels. depth Bx1xHxW metres (> 0); images Bx3xHxW in
// [0,1]; K Bx3x3 pinhole intrinsics at H x W (OpenCV pixel convention: pixel
// (u, v) = centre of column u, row v); poses Bx4x4 rigid transforms named
// a_from_b (x_a = T x_b); person ids Bx1xHxW float, 0 = background, k = instance k.
// Every loss returns a scalar tensor (0 with no eligible pixels, never NaN).
#include <vector>

#include <torch/torch.h>

namespace dnd {

struct LossOptions {
  // Weights (the paper's defaults); a weight of 0 switches its term off.
  double depth_weight = 0.001;       // lambda_d: sparse-depth L1 (metres)
  double photometric_weight = 1.0;   // lambda_ph
  double smoothness_weight = 0.3;    // lambda_s
  double fsc_weight = 0.1;           // lambda_f: flow-guided shape constraint
  double nsc_weight = 0.001;         // lambda_n: normal-guided scale constraint (metres)
  double ssim_alpha = 0.85;          // photometric mix: alpha SSIM + (1 - alpha) L1
  double ground_max_angle_deg = 8.0; // NSC: a pixel is ground when its normal is this close to up
  int ground_min_pixels = 100;       // NSC: fewer ground pixels -> no plane, no NSC term
  int contact_rows = 3;              // NSC: lowest mask rows that define the ground contact
  double flow_max_photo_error = 0.15;// FSC: flow-warped colour farther than this (mean abs) = bad flow
  int min_instance_pixels = 20;      // FSC/NSC: smaller person instances are skipped
};

// Points in camera coordinates for every pixel: depth * K^-1 [u, v, 1]. Bx3xHxW.
torch::Tensor BackprojectDepth(const torch::Tensor& depth, const torch::Tensor& K);

// Samples `source` (BxCxHxW) at the pixels where target pixels land in the source
// camera: backproject with `target_depth`, apply `source_from_target`, project with
// K. `valid` (Bx1xHxW, float 0/1) marks points in front of the camera and inside
// the image.
torch::Tensor WarpToTarget(const torch::Tensor& source, const torch::Tensor& target_depth,
                           const torch::Tensor& K, const torch::Tensor& source_from_target,
                           torch::Tensor* valid);

// Samples `source` at target pixel + flow (flow Bx2xHxW, pixels, x then y).
torch::Tensor WarpByFlow(const torch::Tensor& source, const torch::Tensor& flow, torch::Tensor* valid);

// Per-pixel structural similarity over 3x3 windows (Wang et al. 2004), Bx3xHxW.
torch::Tensor Ssim(const torch::Tensor& x, const torch::Tensor& y);
// Per-pixel photometric error alpha (1 - SSIM) / 2 + (1 - alpha) |x - y|, Bx1xHxW.
torch::Tensor PhotometricError(const torch::Tensor& x, const torch::Tensor& y, double alpha);

// Sparse-depth L1 over pixels where `prior` > 0 and `weight_mask` (Bx1xHxW, 0/1) is 1.
torch::Tensor SparseDepthLoss(const torch::Tensor& depth, const torch::Tensor& prior,
                              const torch::Tensor& weight_mask);

// Minimum-reprojection photometric loss (Monodepth2, Godard et al. ICCV 2019):
// per pixel the minimum over sources of the warped error; pixels where an
// unwarped source already matches better (auto-mask: static camera or objects
// moving with it) and person pixels (ids > 0) are excluded.
torch::Tensor PhotometricLoss(const torch::Tensor& target, const std::vector<torch::Tensor>& sources,
                              const std::vector<torch::Tensor>& source_from_target,
                              const torch::Tensor& depth, const torch::Tensor& K,
                              const torch::Tensor& person_ids, double alpha);

// Edge-aware smoothness of the mean-normalised inverse depth (Godard et al. 2017/2019).
torch::Tensor SmoothnessLoss(const torch::Tensor& depth, const torch::Tensor& image);

// Unit surface normals from depth: the cross product of the backprojected
// right and lower neighbours, oriented towards the camera. Bx3xHxW (last row and
// column repeat their neighbours).
torch::Tensor NormalsFromDepth(const torch::Tensor& depth, const torch::Tensor& K);

// Flow-guided shape constraint (DnD §3.3): for every person instance of the
// target, the neighbour's predicted depth warped by the flow (target -> source
// pixels), normalised by its instance median, must equal the target's depth
// normalised by its median (L1). Pixels where the flow-warped source colour does
// not match the target (bad flow, occlusion) are dropped.
torch::Tensor FscLoss(const torch::Tensor& depth, const torch::Tensor& source_depth,
                      const torch::Tensor& flow, const torch::Tensor& image,
                      const torch::Tensor& source_image, const torch::Tensor& person_ids,
                      const LossOptions& options);

// Normal-guided scale constraint (DnD §3.3): ground pixels (normal within
// ground_max_angle_deg of `up_in_cam`, Bx3 unit vectors, not person) give the
// floor plane up . X + d = 0 (d = median over them); for each person the ray
// through the mean of its lowest mask pixels meets the plane at the contact depth,
// and all that person's pixels are pulled to it (L1, metres). The plane and the
// contact depth are targets (no gradient through them).
// `floor_in_cam` (Bx4: unit up n and offset d of n . X + d = 0 in the camera, from
// the metric map's floor) replaces the plane estimated from the prediction when
// given (an undefined tensor: estimate, as the paper does); a prediction early in
// training has no trustworthy normals, the map's floor is exact.
// A person whose lowest mask row is not its contact is skipped: one touching the
// image's bottom border (the feet are outside), or one standing behind another
// person whose mask continues right below its lowest pixels (the feet are hidden);
// their contact ray would meet the floor beyond them and pull them too far.
torch::Tensor NscLoss(const torch::Tensor& depth, const torch::Tensor& K,
                      const torch::Tensor& up_in_cam, const torch::Tensor& person_ids,
                      const LossOptions& options, const torch::Tensor& floor_in_cam = {});

}  // namespace dnd
