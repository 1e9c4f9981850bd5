#include "depth/network/segmenter_net.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "core/error.h"
#include "depth/network/model_io.h"

namespace dnd {
namespace {

namespace nn = torch::nn;

// conv 3x3 - BN - ReLU, twice; the first may stride.
nn::Sequential DoubleConv(int in, int out, int stride) {
  return nn::Sequential(
      nn::Conv2d(nn::Conv2dOptions(in, out, 3).stride(stride).padding(1).bias(false)), nn::BatchNorm2d(out),
      nn::ReLU(nn::ReLUOptions(true)),
      nn::Conv2d(nn::Conv2dOptions(out, out, 3).padding(1).bias(false)), nn::BatchNorm2d(out),
      nn::ReLU(nn::ReLUOptions(true)));
}

int ChannelsAt(const SegmenterConfig& config, int level) { return config.width << std::min(level, 3); }

}  // namespace

bool SegmenterConfig::Check(std::string* why) const {
  auto fail = [&](const std::string& msg) {
    if (why) *why = msg;
    return false;
  };
  if (width < 4 || width > 256) return fail("segmenter width must be in [4, 256]");
  if (levels < 1 || levels > 6) return fail("segmenter levels must be in [1, 6]");
  const int multiple = 1 << levels;
  if (input_width < 32 || input_height < 32 || input_width % multiple || input_height % multiple)
    return fail(fmt::format("segmenter input size must be >= 32 and a multiple of {}", multiple));
  return true;
}

nlohmann::json SegmenterConfig::ToJson() const {
  return {{"format", kSegmenterFormat}, {"version", kSegmenterFormatVersion}, {"width", width},
          {"levels", levels},           {"input_width", input_width},       {"input_height", input_height},
          {"scale_output", scale_output}};
}

SegmenterConfig SegmenterConfig::FromJson(const nlohmann::json& json, const std::string& file) {
  if (!json.is_object() || json.value("format", std::string()) != kSegmenterFormat)
    throw InputError(file, 0, fmt::format("not a person-segmenter model JSON (format must be '{}')", kSegmenterFormat));
  if (json.value("version", -1) != kSegmenterFormatVersion)
    throw InputError(file, 0, fmt::format("segmenter format version {} (this build reads {})",
                                          json.value("version", -1), kSegmenterFormatVersion));
  SegmenterConfig config;
  try {
    config.width = json.at("width").get<int>();
    config.levels = json.at("levels").get<int>();
    config.input_width = json.at("input_width").get<int>();
    config.input_height = json.at("input_height").get<int>();
    config.scale_output = json.value("scale_output", false);  // absent in the first shipped model
  } catch (const nlohmann::json::exception& e) {
    throw InputError(file, 0, std::string("segmenter JSON: ") + e.what());
  }
  std::string why;
  if (!config.Check(&why)) throw InputError(file, 0, why);
  return config;
}

PersonSegmenterNetImpl::PersonSegmenterNetImpl(const SegmenterConfig& c) : config(c) {
  std::string why;
  if (!config.Check(&why)) throw InputError("segmenter config: " + why);
  for (int level = 0; level <= config.levels; ++level) {
    const int in = level == 0 ? 3 : ChannelsAt(config, level - 1);
    down.push_back(register_module(fmt::format("down{}", level), DoubleConv(in, ChannelsAt(config, level), level == 0 ? 1 : 2)));
  }
  // up[l] fuses the upsampled level l+1 with the skip of level l.
  for (int level = config.levels - 1; level >= 0; --level) {
    const int channels = ChannelsAt(config, level);
    up.push_back(register_module(fmt::format("up{}", level),
                                 DoubleConv(ChannelsAt(config, level + 1) + channels, channels, 1)));
  }
  head = register_module("head", nn::Conv2d(nn::Conv2dOptions(config.width, config.Outputs(), 1)));
  if (config.scale_output) {
    // Start the scale output at a head of 6 % of the image width (a person at about
    // 3.5 m with a 60-degree lens), not at the full width.
    torch::NoGradGuard no_grad;
    head->bias[2].fill_(std::log(0.06));
  }
}

torch::Tensor PersonSegmenterNetImpl::forward(const torch::Tensor& rgb) {
  // Centred and scaled to about unit variance (no ImageNet statistics: trained from scratch).
  torch::Tensor x = (rgb - 0.5) / 0.25;
  std::vector<torch::Tensor> skips;
  for (auto& block : down) {
    x = block->forward(x);
    skips.push_back(x);
  }
  x = skips.back();
  for (size_t i = 0; i < up.size(); ++i) {
    const torch::Tensor& skip = skips[skips.size() - 2 - i];
    x = torch::nn::functional::interpolate(
        x, torch::nn::functional::InterpolateFuncOptions()
               .size(std::vector<int64_t>{skip.size(2), skip.size(3)})
               .mode(torch::kBilinear)
               .align_corners(false));
    x = up[i]->forward(torch::cat({x, skip}, 1));
  }
  return head->forward(x);
}

void SavePersonSegmenter(PersonSegmenterNet net, const fs::path& model_path, const nlohmann::json& extra) {
  nlohmann::json json = net->config.ToJson();
  for (auto it = extra.begin(); it != extra.end(); ++it)
    if (!json.contains(it.key())) json[it.key()] = it.value();
  SaveModuleWithJson(*net, model_path, json);
}

PersonSegmenterNet LoadPersonSegmenter(const fs::path& model_path) {
  const nlohmann::json json = ReadModelJson(model_path);
  PersonSegmenterNet net(SegmenterConfig::FromJson(json, ModelJsonPath(model_path).string()));
  LoadModuleChecked(*net, model_path);
  net->eval();
  return net;
}

}  // namespace dnd

namespace dnd {

void CopySegmenterWeights(PersonSegmenterNet from, PersonSegmenterNet to) {
  SegmenterConfig a = from->config, b = to->config;
  a.scale_output = b.scale_output = false;
  if (a.ToJson() != b.ToJson()) throw InputError("segmenter weights: the architectures differ beyond their outputs");
  torch::NoGradGuard no_grad;
  const auto source = from->named_parameters(true);
  for (auto& item : to->named_parameters(true)) {
    const torch::Tensor& src = source[item.key()];
    torch::Tensor& dst = item.value();
    if (src.sizes() == dst.sizes()) {
      dst.copy_(src);
    } else {
      const int64_t shared = std::min(src.size(0), dst.size(0));  // the head's output channels
      dst.narrow(0, 0, shared).copy_(src.narrow(0, 0, shared));
    }
  }
  const auto source_buffers = from->named_buffers(true);
  for (auto& item : to->named_buffers(true)) item.value().copy_(source_buffers[item.key()]);
}

}  // namespace dnd
