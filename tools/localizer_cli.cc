#include "tools/localizer_cli.h"

#include "tools/number_checks.h"

namespace dnd {

void AddLocalizerFlags(CLI::App* command, LocalizerFlags* flags) {
  command->add_option("--seed", flags->seed, "RANSAC / FLANN seed (same seed, same poses)")->capture_default_str();
  command->add_option("--max-features", flags->max_features, "SIFT keypoints per query (0 = all)")
      ->capture_default_str()
      ->check(NonNegativeNumber());
  command
      ->add_option("--query-first-octave", flags->query_first_octave,
                   "SIFT first octave of the queries: 0 = the image's resolution (the default, whatever the "
                   "map was built with), -1 = doubled first (slower); images under 640 px on their longer "
                   "side are doubled anyway")
      ->capture_default_str()
      ->check(CLI::IsMember({-1, 0}));
  command->add_option("--min-inliers", flags->min_inliers, "Fewer inliers: not localised")
      ->capture_default_str()
      ->check(AtLeast(4));
  command
      ->add_option("--min-tentative-inliers", flags->min_tentative_inliers,
                   "A first pose with this many inliers (but under --min-inliers) is kept only if active search "
                   "around it reaches --min-inliers (>= --min-inliers: off)")
      ->capture_default_str()
      ->check(AtLeast(4));
  command->add_option("--max-error", flags->max_error_px, "RANSAC inlier threshold, pixels")
      ->capture_default_str()
      ->check(PositiveNumber());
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
  options->matching.seed = flags.seed;
  options->pose.ransac.seed = flags.seed;
  options->features.max_features = flags.max_features;
  options->features.first_octave = flags.query_first_octave;
  options->min_inliers = flags.min_inliers;
  options->min_tentative_inliers = flags.min_tentative_inliers;
  options->pose.ransac.max_error = flags.max_error_px;
  options->retrieval.top_k = flags.top_k;
  options->verification.min_confidence = flags.min_confidence;
  options->verification.rival_slide_m = flags.rival_slide_m;
  options->doubled_octave_retry = flags.doubled_octave_retry;
  options->verification.find_rival = flags.rival;
}

}  // namespace dnd
