#include "depth/network/network_config.h"

#include <fmt/format.h>

#include "core/error.h"

namespace dnd {

NetworkConfig NetworkConfig::ForSize(const std::string& size) {
  NetworkConfig config;
  config.size = size;
  if (size == "small") {
    config.blocks = {2, 2, 2, 2};
    config.width = 16;
  } else if (size == "base") {
    config.blocks = {2, 2, 2, 2};
    config.width = 32;
  } else if (size == "paper") {
    config.blocks = {3, 4, 6, 3};
    config.width = 64;
  } else {
    throw InputError(fmt::format("unknown network size '{}' (expected small, base or paper)", size));
  }
  return config;
}

bool NetworkConfig::Check(std::string* why) const {
  auto fail = [&](const std::string& msg) {
    if (why) *why = msg;
    return false;
  };
  if (blocks.size() != 4) return fail("network needs exactly 4 encoder stages");
  for (int b : blocks)
    if (b < 1 || b > 64) return fail("blocks per stage must be in [1, 64]");
  if (width < 4 || width > 512) return fail("width must be in [4, 512]");
  // The decoder resizes to each skip's size, so any size works; multiples of 8
  // keep the 1/2, 1/4, 1/8 outputs exact.
  if (input_width < 64 || input_height < 64 || input_width % 8 || input_height % 8)
    return fail("input size must be >= 64 and a multiple of 8");
  if (!(min_depth > 0) || !(max_depth > min_depth)) return fail("need 0 < min_depth < max_depth");
  if (output != "log_depth" && output != "prior_residual")
    return fail("output must be log_depth or prior_residual");
  if (!(residual_range > 0)) return fail("residual_range must be > 0");
  return true;
}

nlohmann::json NetworkConfig::ToJson() const {
  return nlohmann::json{{"format", kNetworkFormat},   {"version", kNetworkFormatVersion},
                        {"size", size},               {"blocks", blocks},
                        {"width", width},             {"input_width", input_width},
                        {"input_height", input_height}, {"min_depth", min_depth},
                        {"max_depth", max_depth},     {"output", output},
                        {"residual_range", residual_range}};
}

NetworkConfig NetworkConfig::FromJson(const nlohmann::json& json, const std::string& file) {
  NetworkConfig config;
  try {
    if (json.at("format").get<std::string>() != kNetworkFormat)
      throw InputError(file, 0, "not a dnd completion-network description");
    if (json.at("version").get<int>() != kNetworkFormatVersion)
      throw InputError(file, 0,
                       fmt::format("network format version {} (this build reads {})",
                                   json.at("version").get<int>(), kNetworkFormatVersion));
    config.size = json.at("size").get<std::string>();
    config.blocks = json.at("blocks").get<std::vector<int>>();
    config.width = json.at("width").get<int>();
    config.input_width = json.at("input_width").get<int>();
    config.input_height = json.at("input_height").get<int>();
    config.min_depth = json.at("min_depth").get<double>();
    config.max_depth = json.at("max_depth").get<double>();
    config.output = json.at("output").get<std::string>();
    config.residual_range = json.at("residual_range").get<double>();
  } catch (const nlohmann::json::exception& e) {
    throw InputError(file, 0, std::string("bad network description: ") + e.what());
  }
  std::string why;
  if (!config.Check(&why)) throw InputError(file, 0, "bad network description: " + why);
  return config;
}

bool NetworkConfig::operator==(const NetworkConfig& o) const {
  return size == o.size && blocks == o.blocks && width == o.width &&
         input_width == o.input_width && input_height == o.input_height &&
         min_depth == o.min_depth && max_depth == o.max_depth && output == o.output &&
         residual_range == o.residual_range;
}

}  // namespace dnd
