#pragma once
// IP-Basic-style morphological depth completion: Ku, Harakeh and Waslander, "In
// Defense of Classical Image Processing: Fast Depth Completion on the CPU", CRV
// 2018 (the `fill_in_fast` variant). Depth is inverted so that dilation (a max
// filter) lets near points win over far ones, then: custom-kernel dilation, hole
// closing, small-hole fill, (optional) column extrapolation, large-hole fill,
// median and bilateral blur, inversion back.
//
// Departure from the paper, for indoor map priors that are far sparser than a
// 64-beam LiDAR: the large-hole fill is repeated until no hole is left (up to
// `max_large_fill_iterations`), and any pixel still empty then takes its nearest
// filled value, so the output is always dense.
#include <string>

#include <opencv2/core.hpp>

namespace dnd {

enum class IpBasicKernel { kFull, kCross, kDiamond };

struct IpBasicOptions {
  double max_depth = 20.0;    // metres; inversion offset (d -> max_depth - d); deeper priors are clamped
  int dilation_size = 5;      // pixels (odd), first dilation kernel size (paper: 5x5 diamond)
  IpBasicKernel dilation_kernel = IpBasicKernel::kDiamond;
  int closing_size = 5;       // pixels (odd), hole closing with a full kernel
  int small_fill_size = 7;    // pixels (odd), small-hole fill with a full kernel
  int large_fill_size = 31;   // pixels (odd), large-hole fill with a full kernel
  int max_large_fill_iterations = 8;
  bool extrapolate_columns = false;  // paper's "extend highest pixel to the top" (for LiDAR)
  int median_size = 5;        // 0 = off; 3 or 5 (OpenCV supports only these on float)
  bool bilateral_blur = true; // paper: bilateral (d = 5, sigma_colour 1.5 m, sigma_space 2 px)
  double bilateral_sigma_depth = 1.5;  // metres, in the inverted domain
  double bilateral_sigma_space = 2.0;  // pixels
  bool Check(std::string* why) const;
};

// `sparse_depth`: CV_32F metres, 0 = empty. Returns a dense CV_32F map (every
// pixel > 0) unless the input has no valid pixel (then all zero). Valid input
// pixels are smoothed like the rest, as in the paper. Throws InputError on a bad
// type or invalid options.
cv::Mat IpBasicComplete(const cv::Mat& sparse_depth, const IpBasicOptions& options = {});

}  // namespace dnd
