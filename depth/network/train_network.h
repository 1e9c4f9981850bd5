#pragma once
// `dnd train`: self-supervised training of the completion network on venue
// recordings (DESIGN.md §6). Public, libtorch-free entry point for the CLI.
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/fs.h"

namespace dnd {

struct TrainNetworkOptions {
  // Pairwise: DATASET/train folders (kapture sequences with poses and optional
  // masks) and the map bundle of each one's venue (priors are reprojected from it).
  std::vector<fs::path> maps;
  std::vector<fs::path> inputs;
  fs::path out;          // model file M.pt (M.json is written beside it)
  std::string size = "small";  // small | base | paper
  int epochs = 10;       // used when steps == 0
  int64_t steps = 0;     // total optimisation steps (0 = epochs x batches per epoch)
  int batch = 4;
  double learning_rate = 1e-4;  // halved after half of the steps
  // Loss weights (paper defaults) and the ablation switches.
  double depth_weight = 0.001, photometric_weight = 1.0, smoothness_weight = 0.3;
  double fsc_weight = 0.1, nsc_weight = 0.001;
  bool no_fsc = false, no_nsc = false;
  bool photometric_only = false;  // only L_ph (the paper's ablation row)
  // Per input a kapture with GT depth: supervised L1 instead (an upper bound, not self-supervised).
  std::vector<fs::path> supervised;
  fs::path resume;       // checkpoint to continue from (<out>.ckpt.pt)
  fs::path init;         // start from this model's weights (same architecture), e.g. the shipped one
  bool architecture_from_init = false;  // with init: its architecture, whatever `size` says
  int threads = 0;       // libtorch intra-op threads (0 = default)
  int loader_threads = 1;
  int checkpoint_every = 200;  // steps
  fs::path log;          // loss log CSV (empty = <out>.loss.csv)
  int num_scales = 4;
  double time_limit_s = 0;  // stop early (and save) after this much wall time; 0 = none
  uint64_t seed = 1;
  Eigen::Vector3d up_in_world = Eigen::Vector3d::UnitZ();
  std::string prior_masks = "appearance";  // occluder removal in the training prior: appearance | gt | none
  bool Check(std::string* why) const;
};

struct TrainNetworkReport {
  int64_t steps = 0;
  int64_t frames = 0, samples = 0, sequences = 0;
  double seconds = 0;
  // Mean of the last min(50, steps) steps, unweighted terms.
  double total = 0, depth = 0, photometric = 0, smoothness = 0, fsc = 0, nsc = 0, supervised = 0;
  double first_total = 0;  // mean of the first min(50, steps) steps
  std::string Summary() const;
};

// Trains and writes options.out (+ .json) atomically; checkpoints every
// checkpoint_every steps. Throws InputError on bad input (missing map, no poses,
// a checkpoint of another architecture).
TrainNetworkReport TrainNetwork(const TrainNetworkOptions& options);

}  // namespace dnd
