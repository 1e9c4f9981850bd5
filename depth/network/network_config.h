#pragma once
// Architecture of the completion network (DESIGN.md §6), as plain data so that the
// trainer, the inference backend and the model's JSON side file agree on it
// without any libtorch type.
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace dnd {

struct NetworkConfig {
  std::string size = "small";            // "small", "base", "paper" or "custom"
  std::vector<int> blocks = {2, 2, 2, 2};  // residual blocks per RGB stage (ResNet-34: 3,4,6,3)
  int width = 16;                        // channels of the first stage (ResNet: 64); doubles per stage
  int input_width = 320;                 // pixels: every frame is resized to this internally
  int input_height = 240;                // pixels
  double min_depth = 0.1;                // metres: output range of the depth head
  double max_depth = 20.0;               // metres; also the input normaliser (depth / max_depth)
  // Depth head: "log_depth" = sigmoid onto [log min, log max]; "prior_residual" =
  // log-depth relative to a parameter-free push-pull fill of the sparse prior,
  // bounded to a factor exp(+-residual_range): an untrained network already
  // returns the filled prior, and training learns where (people, holes) and how
  // much to depart from it.
  std::string output = "prior_residual";
  double residual_range = 2.0;           // log units (factor ~7.4 either way)

  // The named presets: small = ResNet-18 layout at quarter width (fast on a CPU),
  // base = ResNet-18 at half width, paper = ResNet-34 at full width (a GPU model).
  // Throws InputError on an unknown name.
  static NetworkConfig ForSize(const std::string& size);

  bool Check(std::string* why) const;
  nlohmann::json ToJson() const;
  // Throws InputError naming `file` when a key is missing or has the wrong type.
  static NetworkConfig FromJson(const nlohmann::json& json, const std::string& file);
  bool operator==(const NetworkConfig& other) const;
  bool operator!=(const NetworkConfig& other) const { return !(*this == other); }
};

// "dnd-completion-net": the format tag written into every model JSON.
inline constexpr const char* kNetworkFormat = "dnd-completion-net";
inline constexpr int kNetworkFormatVersion = 1;

}  // namespace dnd
