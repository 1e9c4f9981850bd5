#pragma once
// The localiser's flags that dnd localize, query and serve share (LocalizerOptions:
// the seed, the query features, the inlier bounds, retrieval depth, the
// verification's threshold, the rival, the doubled-octave retry), declared once so that the three spell, default,
// explain and check them the same way: a setting studied with dnd localize runs unchanged through the others.
#include <cstdint>

#include <CLI/CLI.hpp>

#include "localize/localizer.h"

namespace dnd {

// Defaults: LocalizerOptions' own.
struct LocalizerFlags {
  uint64_t seed = LocalizerOptions{}.pose.ransac.seed;  // also the matching's
  int max_features = LocalizerOptions{}.features.max_features;
  int query_first_octave = LocalizerOptions{}.features.first_octave;
  int min_inliers = LocalizerOptions{}.min_inliers;
  int min_tentative_inliers = LocalizerOptions{}.min_tentative_inliers;
  double max_error_px = LocalizerOptions{}.pose.ransac.max_error;
  int top_k = LocalizerOptions{}.retrieval.top_k;
  double min_confidence = LocalizerOptions{}.verification.min_confidence;
  double rival_slide_m = LocalizerOptions{}.verification.rival_slide_m;
  bool doubled_octave_retry = LocalizerOptions{}.doubled_octave_retry;
  bool rival = LocalizerOptions{}.verification.find_rival;
};

// Adds --seed, --max-features, --query-first-octave, --min-inliers,
// --min-tentative-inliers, --max-error, --top-k, --min-confidence, --rival-slide,
// --doubled-octave-retry / --no-doubled-octave-retry and --rival / --no-rival to `command`; a value out of
// range is refused by the parser with the flag's name (exit 2).
void AddLocalizerFlags(CLI::App* command, LocalizerFlags* flags);
// Sets the options those flags stand for; leaves the others as they are.
void ApplyLocalizerFlags(const LocalizerFlags& flags, LocalizerOptions* options);

}  // namespace dnd
