#pragma once
// Flags shared by the commands that drive a QueryPipeline (query, serve, robustness,
// demo), so that each spells them, defaults them and checks them the same way.
#include <optional>
#include <string>

#include <CLI/CLI.hpp>

#include "query/query_pipeline.h"
#include "tools/localizer_cli.h"

namespace dnd {

struct PipelineFlags {
  std::string method = "network";
  std::string model;       // empty: the shipped default model
  std::string occluders = "learned";
  std::string detector;    // person detector folder (occluders = detector)
  std::string people = "contact";  // network: people's depth from their ground contact or the network
  std::string segmenter;   // person segmenter .pt (occluders = learned; empty = shipped)
  // PersonVerificationOptions::min_inconsistent; unset: QueryPipelineOptions::image_only_verify_masks decides
  std::optional<double> verify_masks;
  int mask_growth = MaskGrowthOptions().pixels;
  std::string second_opinion = SecondOpinionOptions().model_path;
  bool no_ceiling_bound = false;  // DepthPipelineOptions::ceiling_bound off
  bool no_floor_bound = false;    // DepthPipelineOptions::floor_bound off
  LocalizerFlags localizer;       // dnd localize's (tools/localizer_cli.h)
  double max_depth = 20.0;
};

// Adds --method, --model, --masks, --detector, --segmenter, --verify-masks, --mask-growth, --second-opinion,
// --no-ceiling-bound, --no-floor-bound, --max-depth to `command`, and with_localizer, dnd localize's localiser flags
// (AddLocalizerFlags: --top-k, --min-confidence, --rival-slide, --[no-]doubled-octave-retry, --[no-]rival).
void AddPipelineFlags(CLI::App* command, PipelineFlags* flags, bool with_localizer = true);
// Adds --verify-masks (PersonVerificationOptions::min_inconsistent) to `command`, whose
// learned-masks choice is `masks_flag` (e.g. "--masks learned"); `dnd depth` shares it.
// Unset unless given ("auto" in --help): the map decides (WithVenueModels).
void AddVerifyMasksFlag(CLI::App* command, std::optional<double>* verify_masks, const std::string& masks_flag);
// Adds --mask-growth (MaskGrowthOptions::pixels); `dnd depth` shares it.
void AddMaskGrowthFlag(CLI::App* command, int* grow_pixels);
// Adds --second-opinion (SecondOpinionOptions::model_path); `dnd depth` shares it.
void AddSecondOpinionFlag(CLI::App* command, std::string* model_path);
// Adds --no-ceiling-bound (DepthPipelineOptions::ceiling_bound off); `dnd depth` shares it.
void AddNoCeilingBoundFlag(CLI::App* command, bool* no_ceiling_bound);
// Adds --no-floor-bound (DepthPipelineOptions::floor_bound off); `dnd depth` shares it.
void AddNoFloorBoundFlag(CLI::App* command, bool* no_floor_bound);
// Builds checked options (the networks on one thread each); throws InputError with
// the flag's name on a bad value.
QueryPipelineOptions PipelineOptionsFromFlags(const PipelineFlags& flags);

}  // namespace dnd
