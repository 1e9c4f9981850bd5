#include "tools/localizer_cli.h"

#include "tools/number_checks.h"

namespace dnd {

void AddLocalizerFlags(CLI::App* command, LocalizerFlags* flags) {
  command->add_option("--top-k", flags->top_k, "Database images retrieved per query")
      ->capture_default_str()
      ->check(PositiveNumber());
  command
      ->add_option("--min-confidence", flags->min_confidence,
                   "Poses whose verification confidence (inliers, their spread, the gap to a pose elsewhere, the "
                   "map rendered at the pose, the covariance) is below this are refused with the reason (0 = none)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  command
      ->add_option("--rival-slide", flags->rival_slide_m,
                   "Also search the rival from starts this far sideways (metres; 0 = off): a far wall lets a step "
                   "trade for a turn (docs/localize.md, 'The rival from slide starts')")
      ->capture_default_str()
      ->check(NonNegativeNumber());
  command
      ->add_flag("--doubled-octave-retry,!--no-doubled-octave-retry", flags->doubled_octave_retry,
                 "A query extracted at octave 0 that neither registers nor is refused is extracted again at the "
                 "doubled octave and tried once more (crowded views: more keypoints on the background); on by "
                 "default")
      ->capture_default_str();
  command
      ->add_flag("--rival,!--no-rival", flags->rival,
                 "Also refuse a pose when another minimum of the reprojection cost on the same matches, searched "
                 "like it, re-matches about as many points (a weak pose: one-sided 5 %; one with many, spread "
                 "inliers: more points): on sparse maps (--source sfm) it refuses most wrong poses "
                 "(docs/localize.md, 'The rival'); on by default, --no-rival turns it off")
      ->capture_default_str();
}

void ApplyLocalizerFlags(const LocalizerFlags& flags, LocalizerOptions* options) {
  options->retrieval.top_k = flags.top_k;
  options->verification.min_confidence = flags.min_confidence;
  options->verification.rival_slide_m = flags.rival_slide_m;
  options->doubled_octave_retry = flags.doubled_octave_retry;
  options->verification.find_rival = flags.rival;
}

}  // namespace dnd
