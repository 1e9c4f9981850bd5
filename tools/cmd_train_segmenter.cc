// dnd train-segmenter: the person segmenter that finds occluders at query time.
#include <iostream>
#include <memory>
#include <vector>

#include <fmt/format.h>

#include "core/error.h"
#include "depth/network/train_segmenter.h"
#include "depth/people/people_options.h"
#include "tools/commands.h"

namespace dnd {
namespace {

struct TrainSegmenterFlags {
  TrainSegmenterOptions options;
  std::vector<std::string> inputs, maps, val_images, val_masks, scale_depth;
  std::string out, log, init;
};

void RunTrainSegmenter(TrainSegmenterFlags flags) {
  ApplyThreads(flags.options.threads);
  TrainSegmenterOptions& o = flags.options;
  for (const auto& dir : flags.inputs) {
    if (!fs::is_directory(dir)) throw InputError(dir, 0, "training folder not found");
    o.inputs.emplace_back(dir);
  }
  for (const auto& dir : flags.maps) {
    if (!fs::is_directory(dir)) throw InputError(dir, 0, "map bundle folder not found (--input-map)");
    o.maps.emplace_back(dir);
  }
  if (o.inputs.empty() && o.maps.empty()) throw InputError("dnd train-segmenter: give --input or --input-map");
  for (const auto& dir : flags.scale_depth) {
    if (!fs::is_directory(dir)) throw InputError(dir, 0, "scale-depth folder not found");
    o.scale_depth.emplace_back(dir);
  }
  for (const auto& dir : flags.val_images) o.val_images.emplace_back(dir);
  for (const auto& dir : flags.val_masks) o.val_masks.emplace_back(dir);
  o.out = flags.out;
  o.log = flags.log;
  o.init = flags.init;
  const TrainSegmenterReport report = TrainSegmenter(o);
  std::cout << report.Summary() << "\n";
  std::cout << "model: " << o.out.string() << " (+ " << fs::path(o.out).replace_extension(".json").string() << ")\n";
}

}  // namespace

void AddTrainSegmenterCommand(CLI::App& app) {
  auto flags = std::make_shared<TrainSegmenterFlags>();
  auto& o = flags->options;
  CLI::App* cmd = app.add_subcommand(
      "train-segmenter",
      "Train the person segmenter (a small U-Net) that finds the people in a query image, so that\n"
      "the map points behind them leave the depth prior (`dnd depth --masks learned`, the default).\n"
      "Supervised by the person masks of venue recordings: each --input is a kapture folder with\n"
      "images and masks/<image>.png (e.g. DATA/train from dnd synth). Held-out frames given by\n"
      "--val-images DATA/query --val-masks DATA/query_gt are scored (IoU) after training.\n"
      "Writes M.pt (weights) + M.json (architecture, provenance) and a loss log CSV.\n"
      "A map bundle teaches the venue's own people without hand-made masks: --input-map MAP trains on\n"
      "its mapping recording's frames with the movers its transient test found (MAP/masks/), and with\n"
      "--scale and a recording with depth, head widths labelled from that depth; start from the shipped\n"
      "model with --init and pass the result to dnd query/depth with --segmenter.\n"
      "Example: dnd train-segmenter --input s100/train --input s101/train --out models/person_segmenter.pt\n"
      "         dnd train-segmenter --input-map MAP --init models/person_segmenter.pt --scale --steps 400 \\\n"
      "             --out venue_segmenter.pt");
  cmd->add_option("--input", flags->inputs, "Kapture folder with images and masks/ (repeat to mix venues)");
  cmd->add_option("--input-map", flags->maps,
                  "Map bundle whose mover masks label its mapping recording's frames (repeat for several maps)");
  cmd->add_option("--val-images", flags->val_images, "Held-out kapture with images (pairs with --val-masks)");
  cmd->add_option("--val-masks", flags->val_masks, "Held-out kapture with masks/ for the --val-images");
  cmd->add_option("--out", flags->out, "Model file to write (.pt; the .json goes beside it)")->required();
  cmd->add_option("--init", flags->init, "Start from this segmenter's weights (e.g. to continue a run)");
  cmd->add_option("--steps", o.steps, "Optimisation steps")->capture_default_str();
  cmd->add_option("--batch", o.batch, "Crops per step")->capture_default_str();
  cmd->add_option("--crop-width", o.crop_width, "Crop width (multiple of 16)")->capture_default_str();
  cmd->add_option("--crop-height", o.crop_height, "Crop height (multiple of 16)")->capture_default_str();
  cmd->add_option("--width", o.width, "U-Net channels at full resolution")->capture_default_str();
  cmd->add_option("--lr", o.learning_rate, "Adam learning rate (x0.3 at 60 % and 85 % of the steps)")
      ->capture_default_str();
  cmd->add_option("--positive-weight", o.positive_weight, "BCE weight of person pixels")->capture_default_str();
  cmd->add_option("--max-zoom", o.max_zoom,
                  "Zoom augmentation: magnify crops by up to this factor (1 = off; nearer cameras than the recording's)")
      ->capture_default_str();
  cmd->add_option("--person-threshold", o.person_threshold,
                  "Decision threshold written into the model (used where --segmenter-threshold is 0, the default)")
      ->capture_default_str();
  cmd->add_option("--keep-init", o.keep_init_share,
                  "After training, mix the weights back towards --init's by this share (0 = off; 0.5 halfway)")
      ->capture_default_str();
  cmd->add_option("--zoom-share", o.zoom_share, "Share of the crops that are magnified (with --max-zoom > 1)")
      ->capture_default_str();
  cmd->add_flag("--scale", o.scale,
                "Also learn each person's head width in pixels (a third output), from the masks' whole heads:\n"
                "it gives the depth of people whose feet are hidden, also where their masks merge");
  cmd->add_option("--scale-weight", o.scale_weight, "Weight of the head-width loss (L1 on its log)")
      ->capture_default_str();
  cmd->add_option("--scale-depth", flags->scale_depth,
                  fmt::format("Kapture with GT depth of the --input's images (DATA/train_gt from dnd synth --train-depth), one\n"
                              "per --input: the head widths are labelled from depth (f * {} m / z, the width the\n"
                              "ground-contact painting inverts) on every person pixel, so near people whose heads the\n"
                              "border cuts are labelled too",
                              PersonHeadOptions().width_m));
  cmd->add_option("--log", flags->log, "Loss log CSV (default M.pt.loss.csv)");
  cmd->add_option("--time-limit", o.time_limit_s, "Stop after this many seconds and save (0 = none)")
      ->capture_default_str();
  cmd->add_option("--seed", o.seed, "Seed (weights, crops)")->capture_default_str();
  cmd->add_option("--threads", o.threads, "Compute threads (0 = all cores)")->capture_default_str();
  cmd->callback([flags] { RunTrainSegmenter(*flags); });
}

}  // namespace dnd
