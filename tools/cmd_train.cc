// dnd train: self-supervised training of the completion network on venue
// recordings (DESIGN.md §6; DnD, Jung et al. ICCV 2021).
#include <iostream>
#include <memory>
#include <sstream>
#include <vector>

#include <fmt/format.h>

#include "core/error.h"
#include "depth/network/train_network.h"
#include "tools/commands.h"

namespace dnd {
namespace {

struct TrainFlags {
  TrainNetworkOptions options;
  std::vector<std::string> maps, inputs, supervised;
  std::string out, resume, init, log, up = "0,0,1";
};

Eigen::Vector3d ParseUp(const std::string& text) {
  Eigen::Vector3d v;
  char c1 = 0, c2 = 0;
  std::istringstream in(text);
  if (!(in >> v.x() >> c1 >> v.y() >> c2 >> v.z()) || c1 != ',' || c2 != ',')
    throw InputError("--up expects x,y,z (e.g. 0,0,1), got '" + text + "'");
  return v;
}

void RunTrain(TrainFlags flags) {
  ApplyThreads(flags.options.threads);
  TrainNetworkOptions& o = flags.options;
  o.maps.assign(flags.maps.begin(), flags.maps.end());
  o.inputs.assign(flags.inputs.begin(), flags.inputs.end());
  o.out = flags.out;
  o.supervised.assign(flags.supervised.begin(), flags.supervised.end());
  o.resume = flags.resume;
  o.init = flags.init;
  o.log = flags.log;
  o.up_in_world = ParseUp(flags.up);
  for (const auto& m : o.maps)
    if (!fs::is_directory(m)) throw InputError(m.string(), 0, "map bundle folder not found");
  if (!o.supervised.empty())
    std::cerr << "NOTE: --supervised trains on ground-truth depth: an upper bound for comparison, "
                 "not the self-supervised method.\n";
  const TrainNetworkReport report = TrainNetwork(o);
  std::cout << report.Summary() << "\n";
  std::cout << "model: " << o.out.string() << " (+ "
            << fs::path(o.out).replace_extension(".json").string() << ")\n";
}

}  // namespace

void AddTrainCommand(CLI::App& app) {
  auto flags = std::make_shared<TrainFlags>();
  auto& o = flags->options;
  CLI::App* cmd = app.add_subcommand(
      "train",
      "Train the depth-completion network self-supervised on venue recordings.\n"
      "Input: DATASET/train, kapture video sequences (images, world->camera poses, optional\n"
      "person masks under train/masks/<image>.png; no depth). A sequence is the first path\n"
      "component of the image paths; each frame is trained with its t-1 and t+1 neighbours.\n"
      "Sparse priors come from reprojecting the map at each pose; DIS optical flow links people\n"
      "across frames. Losses (paper weights): sparse depth L1 0.001, photometric (SSIM+L1) 1,\n"
      "smoothness 0.3, flow-guided shape constraint 0.1, normal-guided scale constraint 0.001.\n"
      "Writes M.pt (weights) and M.json (architecture), a loss log CSV and a checkpoint\n"
      "M.ckpt.pt every --checkpoint-every steps (continue with --resume M.ckpt.pt).\n"
      "Example: dnd train --map MAP --input DATA/train --out models/my.pt --steps 2000 --threads 2");
  cmd->add_option("--map", flags->maps, "Map bundle folder (from dnd map); repeat with --input to mix venues")
      ->required();
  cmd->add_option("--input", flags->inputs, "Training kapture folder, e.g. DATA/train (one per --map, in order)")
      ->required();
  cmd->add_option("--out", flags->out, "Model file to write (.pt; the .json goes beside it)")->required();
  cmd->add_option("--size", o.size, "Architecture: small (ResNet-18 layout, quarter width, CPU), "
                                    "base (half width), paper (ResNet-34, full width; for a GPU)")
      ->check(CLI::IsMember({"small", "base", "paper"}))
      ->capture_default_str();
  cmd->add_option("--epochs", o.epochs, "Epochs (used when --steps is 0)")->capture_default_str();
  cmd->add_option("--steps", o.steps, "Total optimisation steps (0 = from --epochs)")->capture_default_str();
  cmd->add_option("--batch", o.batch, "Frames per step")->capture_default_str();
  cmd->add_option("--lr", o.learning_rate, "Adam learning rate (halved after half the steps)")->capture_default_str();
  cmd->add_option("--w-depth", o.depth_weight, "Weight of the sparse-depth L1 (metres)")->capture_default_str();
  cmd->add_option("--w-photometric", o.photometric_weight, "Weight of the photometric loss")->capture_default_str();
  cmd->add_option("--w-smoothness", o.smoothness_weight, "Weight of the smoothness loss")->capture_default_str();
  cmd->add_option("--w-fsc", o.fsc_weight, "Weight of the flow-guided shape constraint")->capture_default_str();
  cmd->add_option("--w-nsc", o.nsc_weight, "Weight of the normal-guided scale constraint")->capture_default_str();
  cmd->add_flag("--no-fsc", o.no_fsc, "Ablation: without the flow-guided shape constraint");
  cmd->add_flag("--no-nsc", o.no_nsc, "Ablation: without the normal-guided scale constraint");
  cmd->add_flag("--photometric-only", o.photometric_only, "Ablation: the photometric loss alone");
  cmd->add_option("--supervised", flags->supervised,
                  "UPPER BOUND, not self-supervised: kapture folder with GT depth records for the "
                  "training images (one per --input); trains with L1 to GT instead of the self-supervised losses");
  cmd->add_option("--resume", flags->resume, "Checkpoint to continue from (M.ckpt.pt)");
  cmd->add_option("--init", flags->init,
                  "Start from this model's weights (same --size), e.g. models/dnd_small.pt to fine-tune it on a venue");
  cmd->add_option("--checkpoint-every", o.checkpoint_every, "Steps between checkpoints")->capture_default_str();
  cmd->add_option("--log", flags->log, "Loss log CSV (default M.pt.loss.csv)");
  cmd->add_option("--scales", o.num_scales, "Output scales used in the losses (1-4)")->capture_default_str();
  cmd->add_option("--prior-masks", o.prior_masks,
                  "Occluder removal in the training prior: appearance (as at query time: the network learns to "
                  "overrule background points left on people), gt (the training masks), none")
      ->check(CLI::IsMember({"appearance", "gt", "none"}))
      ->capture_default_str();
  cmd->add_option("--up", flags->up, "Venue up axis in world coordinates (for NSC)")->capture_default_str();
  cmd->add_option("--time-limit", o.time_limit_s, "Stop after this many seconds and save (0 = none)")
      ->capture_default_str();
  cmd->add_option("--seed", o.seed, "Seed (initial weights, batch order)")->capture_default_str();
  cmd->add_option("--loader-threads", o.loader_threads, "Background data-loading threads")->capture_default_str();
  cmd->add_option("--threads", o.threads, "Compute threads (0 = all cores)")->capture_default_str();
  cmd->callback([flags] { RunTrain(*flags); });
}

}  // namespace dnd
