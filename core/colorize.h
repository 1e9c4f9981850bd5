#pragma once
// Colour previews of depth and error maps, for humans (reports, previews/).
#include <opencv2/core.hpp>
#include <string>

namespace dnd {

enum class Colormap { kTurbo, kJet };

struct ColorizeOptions {
  Colormap colormap = Colormap::kTurbo;
  double min_value = 0.0;   // metres mapped to the first colour; <0 = auto (2nd percentile)
  double max_value = -1.0;  // metres mapped to the last colour; <0 = auto (98th percentile)
  bool legend = true;       // append a colour bar with min/max labels at the bottom
  std::string unit = "m";
};

// Returns an 8-bit BGR image; invalid (0 or non-finite) pixels are black.
cv::Mat ColorizeDepth(const cv::Mat& depth, const ColorizeOptions& options = {});

}  // namespace dnd
