#include "depth/network/model_io.h"

#include <unistd.h>

#include <map>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include "core/error.h"

namespace dnd {

fs::path ModelJsonPath(const fs::path& model_path) {
  fs::path json = model_path;
  json.replace_extension(".json");
  return json;
}

void SaveCompletionNet(CompletionNet net, const fs::path& model_path, const nlohmann::json& extra) {
  if (model_path.has_parent_path()) fs::create_directories(model_path.parent_path());
  nlohmann::json json = net->config.ToJson();
  for (auto it = extra.begin(); it != extra.end(); ++it)
    if (!json.contains(it.key())) json[it.key()] = it.value();
  const fs::path tmp = model_path.string() + fmt::format(".tmp.{}", ::getpid());
  torch::save(net, tmp.string());
  fs::rename(tmp, model_path);
  WriteTextFile(ModelJsonPath(model_path), json.dump(2) + "\n");
}

CompletionNet LoadCompletionNet(const fs::path& model_path, NetworkConfig* config_out) {
  const fs::path json_path = ModelJsonPath(model_path);
  if (!fs::exists(model_path)) throw InputError(model_path.string(), 0, "model file not found");
  if (!fs::exists(json_path))
    throw InputError(json_path.string(), 0, "architecture JSON of the model not found");
  nlohmann::json json;
  try {
    json = nlohmann::json::parse(ReadTextFile(json_path));
  } catch (const nlohmann::json::exception& e) {
    throw InputError(json_path.string(), 0, std::string("malformed JSON: ") + e.what());
  }
  const NetworkConfig config = NetworkConfig::FromJson(json, json_path.string());
  CompletionNet net(config);
  // torch::load replaces tensors without checking their shapes: record them first.
  std::vector<std::pair<std::string, std::vector<int64_t>>> expected;
  for (const auto& item : net->named_parameters()) expected.emplace_back(item.key(), item.value().sizes().vec());
  for (const auto& item : net->named_buffers()) expected.emplace_back(item.key(), item.value().sizes().vec());
  const std::string mismatch =
      "weights do not match the architecture in " + json_path.filename().string();
  try {
    torch::load(net, model_path.string());
  } catch (const c10::Error& e) {
    std::string what = e.what_without_backtrace();
    if (what.size() > 300) what = what.substr(0, 300) + "...";
    throw InputError(model_path.string(), 0, mismatch + ": " + what);
  }
  std::map<std::string, std::vector<int64_t>> loaded;
  for (const auto& item : net->named_parameters()) loaded[item.key()] = item.value().sizes().vec();
  for (const auto& item : net->named_buffers()) loaded[item.key()] = item.value().sizes().vec();
  for (const auto& [name, sizes] : expected)
    if (loaded[name] != sizes)
      throw InputError(model_path.string(), 0, mismatch + " (tensor " + name + " has another shape)");
  net->eval();
  if (config_out) *config_out = config;
  return net;
}

}  // namespace dnd
