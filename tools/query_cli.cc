#include "tools/query_cli.h"

#include "core/error.h"

namespace dnd {

void AddPipelineFlags(CLI::App* command, PipelineFlags* flags, bool with_localizer) {
  command->add_option("--method", flags->method,
                      "Completion method: network (the learned model), prior (the sparse map "
                      "prior as it is), nearest, ipbasic, bilateral, ground-contact")
      ->capture_default_str();
  command->add_option("--model", flags->model,
                      "Network model (.pt with its .json beside it); default: the map's own MAP/completion_net.pt "
                      "when dnd map trained one, else the shipped models/dnd_small.pt");
  command->add_option("--people", flags->people,
                      "With --method network, people's depth: contact (each person found by the occluder "
                      "masks painted at its ground contact over the prediction) or network (the network's own)")
      ->check(CLI::IsMember({"contact", "network"}))
      ->capture_default_str();
  const auto mask_sources = CLI::IsMember({"learned", "appearance", "gt", "detector", "none"});
  command->add_option("--masks", flags->occluders,
                      "Person masks, whose pixels' prior points are removed and whose people are painted: "
                      "learned (the person segmenter on the image), appearance (map colour vs query pixel), "
                      "gt (GT person masks, where the command has them), detector (person boxes from "
                      "--detector), none. --occluders, its former name (dnd depth and the other commands "
                      "say --masks), is still accepted but deprecated")
      ->check(mask_sources)
      ->capture_default_str();
  // Hidden (empty group): old scripts keep working, new ones see one name.
  command->add_option("--occluders", flags->occluders, "Deprecated: --masks")->check(mask_sources)->group("");
  command->add_option("--detector", flags->detector,
                      "Person detector folder (<name>.cfg + <name>.weights) for --masks detector");
  command->add_option("--segmenter", flags->segmenter,
                      "Person segmenter .pt for --masks learned; default: MAP/person_segmenter.pt (the venue's own, "
                      "trained by dnd map on its recording's people), else the shipped models/person_segmenter.pt");
  AddVerifyMasksFlag(command, &flags->verify_masks, "--masks learned");
  AddMaskGrowthFlag(command, &flags->mask_growth);
  AddSecondOpinionFlag(command, &flags->second_opinion);
  AddNoCeilingBoundFlag(command, &flags->no_ceiling_bound);
  AddNoFloorBoundFlag(command, &flags->no_floor_bound);
  if (with_localizer) AddLocalizerFlags(command, &flags->localizer);
  command->add_option("--max-depth", flags->max_depth, "Largest depth the completion outputs, metres")
      ->capture_default_str();
}

void AddVerifyMasksFlag(CLI::App* command, std::optional<double>* verify_masks, const std::string& masks_flag) {
  command
      ->add_option("--verify-masks", *verify_masks,
                   "With " + masks_flag +
                       ", keep a person instance only if at least this share of the map points inside it "
                       "disagree in colour with the image (a person hides the map; a false person on a desk "
                       "shows it). 0 = keep all. Real venues where the segmenter marks objects: 0.35 (TUM fr1 "
                       "dev F+B 0.116 -> 0.071); on the synthetic venue it drops real people (seed 7 F 0.19 -> "
                       "0.40). Default: 0 with a venue segmenter, 0.1 on a map built from images alone with the "
                       "shipped segmenter (which marks furniture: TUM fr1 dev's image-only map F+B 0.228 -> "
                       "0.203, the Bonn crowd's 0.307 -> 0.300)")
      ->check(CLI::Range(0.0, 1.0))
      ->default_str("auto");
}

void AddMaskGrowthFlag(CLI::App* command, int* grow_pixels) {
  command
      ->add_option("--mask-growth", *grow_pixels,
                   "With --masks learned, pixels a person mask may grow through the map points that disagree in "
                   "colour with the image (the segmenter misses parts of people unlike its training frames; the "
                   "map does not). Points reached are dropped; pixels join the person where the segmenter gives "
                   "them > 0.1. 0 = off (Bonn crowd F 0.174 -> 0.169 with 15; docs/mapping.md)")
      ->check(CLI::Range(0, 200))
      ->capture_default_str();
}

void AddSecondOpinionFlag(CLI::App* command, std::string* model_path) {
  command
      ->add_option("--second-opinion", *model_path,
                   "With --masks learned, a second person segmenter whose people are added where the map confirms "
                   "them (the map points there disagree in colour with the image at least 5x as often as "
                   "elsewhere in the frame): auto = the shipped models/person_segmenter.pt when the first "
                   "segmenter is another (the venue's own), none, or a .pt. A venue's segmenter misses people "
                   "seen unlike its mapping frames; the shipped one marks furniture; docs/mapping.md")
      ->capture_default_str();
}

void AddNoCeilingBoundFlag(CLI::App* command, bool* no_ceiling_bound) {
  command->add_flag("--no-ceiling-bound", *no_ceiling_bound,
                    "Keep the completed depth where a pixel's ray meets the map's ceiling plane first (by default "
                    "it is lowered to the ceiling: nothing is seen through one; maps from dnd map record the plane "
                    "when the ceiling is mapped). An ablation: tiny seeds 1-8 mean F+B 0.093 with the bound, "
                    "0.102 without");
}

void AddNoFloorBoundFlag(CLI::App* command, bool* no_floor_bound) {
  command->add_flag("--no-floor-bound", *no_floor_bound,
                    "Keep the completed depth where a pixel's ray meets the map's floor plane first, over floor the "
                    "map shows (by default it is lowered to the floor: nothing is seen through one; cells of the "
                    "plane without map points on it, or with points well below it, such as tracks beside a "
                    "platform, are not bounded; nor is depth that ends within 0.1 m below the plane). An ablation: tiny "
                    "seeds 1 / 7 / 11 mapped from images alone (--source sfm --mvs), F+B at the GT poses 0.114 / "
                    "0.146 / 0.149 with the bound, 0.118 / 0.156 / 0.165 without");
}

QueryPipelineOptions PipelineOptionsFromFlags(const PipelineFlags& flags) {
  QueryPipelineOptions options;
  options.depth.completion.method = CompletionMethodFromString(flags.method);
  options.depth.completion.model_path = flags.model;
  options.depth.completion.max_depth = flags.max_depth;
  options.depth.completion.people.painting.depth = PeopleDepthFromString(flags.people);
  // One thread per network call: the shipped small models run no faster on two
  // (network_bench, 320x240: 19.7 ms on one thread, 21.5 on two), and the pipeline
  // runs the segmenter beside localisation, whose matching then keeps a core.
  // Service at 640x480: POST median 111-113 -> 105-108 ms (query_bench, 3 runs each).
  options.depth.completion.threads = 1;
  options.depth.occluders.source = OccluderMaskSourceFromString(flags.occluders);
  options.depth.detector.model_dir = flags.detector;
  options.depth.segmenter.model_path = flags.segmenter;
  // An explicit --verify-masks is the caller's choice on every map; by default maps
  // from images alone get QueryPipelineOptions::image_only_verify_masks.
  options.depth.completion.people.verification.min_inconsistent = flags.verify_masks.value_or(0.0);
  if (flags.verify_masks) options.image_only_verify_masks = -1;
  options.depth.completion.people.growth.pixels = flags.mask_growth;
  options.depth.second_opinion.model_path = flags.second_opinion;
  options.depth.ceiling_bound = !flags.no_ceiling_bound;
  options.depth.floor_bound = !flags.no_floor_bound;
  ApplyLocalizerFlags(flags.localizer, &options.localizer);
  std::string why;
  if (!options.Check(&why)) throw InputError("bad option: " + why);
  return options;
}

}  // namespace dnd
