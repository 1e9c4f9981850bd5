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

// Writes both files atomically (temporary name + rename). `extra` is merged into
// the JSON (training provenance: command, steps, losses); it never affects loading.
void SaveCompletionNet(CompletionNet net, const fs::path& model_path,
                       const nlohmann::json& extra = nlohmann::json::object());

// Reads M.json, builds the network and loads M.pt into it (eval mode). Throws
// InputError naming the file when either file is missing, the JSON is malformed or
// of another format, or the weights do not fit the described architecture.
CompletionNet LoadCompletionNet(const fs::path& model_path, NetworkConfig* config = nullptr);

}  // namespace dnd
