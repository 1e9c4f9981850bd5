#include "depth/network/model_io.h"

#include <unistd.h>

#include <cstdlib>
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

fs::path ShippedModelPath(const std::string& file_name, const char* env_var) {
  if (const char* env = std::getenv(env_var); env && *env) return env;
  const fs::path rel = fs::path("models") / file_name;
#ifdef DND_SOURCE_DIR
  // Absolute, from CMake: __FILE__ is relative when ccache rewrites paths (CCACHE_BASEDIR),
  // and would then depend on the working directory.
  const fs::path source_root = DND_SOURCE_DIR;
#else
  const fs::path source_root = fs::path(__FILE__).parent_path().parent_path().parent_path();
#endif
  if (fs::exists(source_root / rel)) return source_root / rel;
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  for (fs::path dir = exe.parent_path(); !ec && !dir.empty() && dir != dir.root_path(); dir = dir.parent_path())
    if (fs::exists(dir / rel)) return dir / rel;
  return source_root / rel;
}

void SaveModuleWithJson(torch::nn::Module& module, const fs::path& model_path, const nlohmann::json& json) {
  if (model_path.has_parent_path()) fs::create_directories(model_path.parent_path());
  const fs::path tmp = model_path.string() + fmt::format(".tmp.{}", ::getpid());
  torch::serialize::OutputArchive archive;
  module.save(archive);
  archive.save_to(tmp.string());
  fs::rename(tmp, model_path);
  WriteTextFile(ModelJsonPath(model_path), json.dump(2) + "\n");
}

nlohmann::json ReadModelJson(const fs::path& model_path) {
  const fs::path json_path = ModelJsonPath(model_path);
  if (!fs::exists(model_path)) throw InputError(model_path.string(), 0, "model file not found");
  if (!fs::exists(json_path))
    throw InputError(json_path.string(), 0, "architecture JSON of the model not found");
  try {
    return nlohmann::json::parse(ReadTextFile(json_path));
  } catch (const nlohmann::json::exception& e) {
    throw InputError(json_path.string(), 0, std::string("malformed JSON: ") + e.what());
  }
}

void LoadModuleChecked(torch::nn::Module& module, const fs::path& model_path) {
  // torch's loader replaces tensors without checking their shapes: record them first.
  std::vector<std::pair<std::string, std::vector<int64_t>>> expected;
  for (const auto& item : module.named_parameters()) expected.emplace_back(item.key(), item.value().sizes().vec());
  for (const auto& item : module.named_buffers()) expected.emplace_back(item.key(), item.value().sizes().vec());
  const std::string mismatch =
      "weights do not match the architecture in " + ModelJsonPath(model_path).filename().string();
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(model_path.string());
    module.load(archive);
  } catch (const c10::Error& e) {
    std::string what = e.what_without_backtrace();
    if (what.size() > 300) what = what.substr(0, 300) + "...";
    throw InputError(model_path.string(), 0, mismatch + ": " + what);
  }
  std::map<std::string, std::vector<int64_t>> loaded;
  for (const auto& item : module.named_parameters()) loaded[item.key()] = item.value().sizes().vec();
  for (const auto& item : module.named_buffers()) loaded[item.key()] = item.value().sizes().vec();
  for (const auto& [name, sizes] : expected)
    if (loaded[name] != sizes)
      throw InputError(model_path.string(), 0, mismatch + " (tensor " + name + " has another shape)");
}

void SaveCompletionNet(CompletionNet net, const fs::path& model_path, const nlohmann::json& extra) {
  nlohmann::json json = net->config.ToJson();
  for (auto it = extra.begin(); it != extra.end(); ++it)
    if (!json.contains(it.key())) json[it.key()] = it.value();
  SaveModuleWithJson(*net, model_path, json);
}

CompletionNet LoadCompletionNet(const fs::path& model_path, NetworkConfig* config_out) {
  const nlohmann::json json = ReadModelJson(model_path);
  const NetworkConfig config = NetworkConfig::FromJson(json, ModelJsonPath(model_path).string());
  CompletionNet net(config);
  LoadModuleChecked(*net, model_path);
  net->eval();
  if (config_out) *config_out = config;
  return net;
}

namespace {

void SetWeightLayout(torch::nn::Module& module, torch::MemoryFormat format) {
  torch::NoGradGuard no_grad;
  for (torch::Tensor& p : module.parameters())
    if (p.dim() == 4) p.set_data(p.data().contiguous(format));
}

}  // namespace

void ToChannelsLast(torch::nn::Module& module) { SetWeightLayout(module, torch::MemoryFormat::ChannelsLast); }

void ToDefaultLayout(torch::nn::Module& module) { SetWeightLayout(module, torch::MemoryFormat::Contiguous); }

}  // namespace dnd
