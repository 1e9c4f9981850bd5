#pragma once
// Saving and loading a completion network: weights with torch::save in M.pt and
// the architecture in M.json beside it (libtorch C++ modules have no TorchScript
// export, so the JSON is what rebuilds the module before the weights load).
// libtorch-only: include from .cc files of depth/ only.
#include <string>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "depth/network/completion_net.h"

namespace dnd {

// M.pt -> M.json.
fs::path ModelJsonPath(const fs::path& model_path);

// A model shipped in the repository: $<env_var> when set, else models/<file_name>
// in the source tree this library was built from, else next to (or above) the
// running executable; when none exists, the source-tree path (the loader then
// names it in its error).
fs::path ShippedModelPath(const std::string& file_name, const char* env_var);

// Any module: weights to M.pt (temporary name + rename) and `json` to M.json.
void SaveModuleWithJson(torch::nn::Module& module, const fs::path& model_path, const nlohmann::json& json);
// M.json parsed; throws InputError naming it when the model file, the JSON or its
// syntax is missing or wrong.
nlohmann::json ReadModelJson(const fs::path& model_path);
// Loads M.pt into `module` (built from the JSON beforehand) and checks that every
// parameter and buffer kept its shape (torch's loader does not); throws InputError
// naming the file otherwise.
void LoadModuleChecked(torch::nn::Module& module, const fs::path& model_path);

// For inference: every 4-D weight of `module` in channels-last layout (NHWC), the
// layout oneDNN's CPU convolutions run fastest with our narrow layers: the person
// segmenter (8-64 channels) 105-140 -> 23-25 ms per 320x240 frame, the small
// completion net 32-46 -> 26-38 ms, outputs equal to 1e-5 (2 shared cores). Feed it
// channels-last inputs too (ChannelsLastInput).
void ToChannelsLast(torch::nn::Module& module);
// Back to the default (NCHW) layout, e.g. before saving, so that model files do not
// depend on how they were trained.
void ToDefaultLayout(torch::nn::Module& module);
inline torch::Tensor ChannelsLastInput(const torch::Tensor& nchw) {
  return nchw.contiguous(torch::MemoryFormat::ChannelsLast);
}

// Writes both files atomically (temporary name + rename). `extra` is merged into
// the JSON (training provenance: command, steps, losses); it never affects loading.
void SaveCompletionNet(CompletionNet net, const fs::path& model_path,
                       const nlohmann::json& extra = nlohmann::json::object());

// Reads M.json, builds the network and loads M.pt into it (eval mode). Throws
// InputError naming the file when either file is missing, the JSON is malformed or
// of another format, or the weights do not fit the described architecture.
CompletionNet LoadCompletionNet(const fs::path& model_path, NetworkConfig* config = nullptr);

}  // namespace dnd
