#include "depth/network/train_network.h"

#include <array>
#include <chrono>
#include <optional>
#include <cmath>
#include <stdexcept>
#include <cstdio>
#include <deque>
#include <fstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "core/error.h"
#include "core/progress.h"
#include "depth/network/model_io.h"
#include "depth/network/network_completer.h"
#include "depth/network/tensor_convert.h"
#include "depth/network/train_data.h"
#include "depth/network/trainer.h"

namespace dnd {
namespace {

torch::Tensor Stack(const std::vector<torch::Tensor>& items) { return torch::cat(items, 0); }

torch::Tensor Matrix(const Eigen::MatrixXd& m) {
  auto t = torch::empty({1, m.rows(), m.cols()}, torch::kFloat);
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) t[0][r][c] = float(m(r, c));
  return t;
}

TrainBatch MakeBatch(const std::vector<TrainSample>& samples, bool supervised) {
  TrainBatch b;
  std::vector<torch::Tensor> img, sparse, ids, K, up, gt, floor;
  std::array<std::vector<torch::Tensor>, 2> simg, ssparse, pose, flow;
  for (const auto& s : samples) {
    img.push_back(TensorFromMat(s.target->rgb));
    sparse.push_back(TensorFromMat(s.target->sparse));
    ids.push_back(TensorFromMat(s.target->ids));
    K.push_back(Matrix(s.target->K));
    up.push_back(Matrix(s.up_in_cam.transpose()).view({1, 3}));
    if (s.floor_in_cam) floor.push_back(Matrix(s.floor_in_cam->transpose()).view({1, 4}));
    if (supervised) gt.push_back(TensorFromMat(s.target->gt));
    for (int k = 0; k < 2; ++k) {
      simg[k].push_back(TensorFromMat(s.sources[k]->rgb));
      ssparse[k].push_back(TensorFromMat(s.sources[k]->sparse));
      pose[k].push_back(Matrix(s.source_from_target[k]));
      if (!s.flow[k].empty()) flow[k].push_back(TensorFromMat(s.flow[k]));
    }
  }
  b.image = Stack(img);
  b.sparse_depth = Stack(sparse);
  b.person_ids = Stack(ids);
  b.K = Stack(K);
  b.up_in_cam = Stack(up);
  // NSC takes the map's floor only when every sample of the batch has it.
  if (floor.size() == samples.size()) b.floor_in_cam = Stack(floor);
  if (supervised) b.gt_depth = Stack(gt);
  for (int k = 0; k < 2; ++k) {
    b.source_images.push_back(Stack(simg[k]));
    b.source_sparse_depth.push_back(Stack(ssparse[k]));
    b.source_from_target.push_back(Stack(pose[k]));
    if (!flow[k].empty()) b.flow_to_source.push_back(Stack(flow[k]));
  }
  return b;
}

std::vector<std::string> PathStrings(const std::vector<fs::path>& paths) {
  std::vector<std::string> out;
  for (const auto& p : paths) out.push_back(p.string());
  return out;
}

struct RunningMean {
  std::deque<LossTerms> window;
  void Add(const LossTerms& t) {
    window.push_back(t);
    if (window.size() > 50) window.pop_front();
  }
  LossTerms Mean() const {
    LossTerms m;
    for (const auto& t : window) {
      m.total += t.total; m.depth += t.depth; m.photometric += t.photometric;
      m.smoothness += t.smoothness; m.fsc += t.fsc; m.nsc += t.nsc; m.supervised += t.supervised;
    }
    const double n = std::max<size_t>(1, window.size());
    m.total /= n; m.depth /= n; m.photometric /= n; m.smoothness /= n; m.fsc /= n; m.nsc /= n;
    m.supervised /= n;
    return m;
  }
};

}  // namespace

bool TrainNetworkOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (maps.empty() || inputs.empty() || out.empty()) return fail("--map, --input and --out are required");
  if (maps.size() != inputs.size()) return fail("give one --map per --input (pairwise, in order)");
  if (!supervised.empty() && supervised.size() != inputs.size())
    return fail("give one --supervised folder per --input");
  if (out.extension() != ".pt") return fail("--out must end in .pt (the architecture goes to .json beside it)");
  if (batch < 1 || batch > 64) return fail("--batch must be in [1, 64]");
  if (steps < 0 || epochs < 1) return fail("--steps must be >= 0 and --epochs >= 1");
  if (!(learning_rate > 0)) return fail("--lr must be > 0");
  if (threads < 0 || loader_threads < 1) return fail("--threads must be >= 0, loader threads >= 1");
  if (checkpoint_every < 1) return fail("--checkpoint-every must be >= 1");
  if (num_scales < 1 || num_scales > 4) return fail("--scales must be in [1, 4]");
  if (!(up_in_world.norm() > 0)) return fail("--up must be a non-zero vector");
  return true;
}

std::string TrainNetworkReport::Summary() const {
  return fmt::format(
      "{} steps in {:.0f} s on {} samples ({} frames, {} sequences); loss {:.4f} -> {:.4f} "
      "(depth {:.3f} m, photometric {:.4f}, smoothness {:.4f}, fsc {:.4f}, nsc {:.3f} m{})",
      steps, seconds, samples, frames, sequences, first_total, total, depth, photometric, smoothness,
      fsc, nsc, supervised > 0 ? fmt::format(", supervised L1 {:.3f} m", supervised) : "");
}

TrainNetworkReport TrainNetwork(const TrainNetworkOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("dnd train: " + why);
  if (options.threads > 0) torch::set_num_threads(options.threads);
  const auto start = std::chrono::steady_clock::now();

  NetworkConfig config = NetworkConfig::ForSize(options.size);
  // The model to fine-tune from, loaded once: its architecture may be the run's.
  std::optional<CompletionNet> init;
  NetworkConfig init_config;
  if (!options.init.empty() && options.resume.empty()) init = LoadCompletionNet(options.init, &init_config);
  if (options.architecture_from_init && !options.init.empty()) {
    if (init)
      config = init_config;
    else
      LoadCompletionNet(options.init, &config);  // resuming: the checkpoint holds the weights
  }
  TrainerOptions topt;
  topt.learning_rate = options.learning_rate;
  topt.num_scales = options.num_scales;
  topt.supervised = !options.supervised.empty();
  auto& lo = topt.loss;
  lo.depth_weight = options.depth_weight;
  lo.photometric_weight = options.photometric_weight;
  lo.smoothness_weight = options.smoothness_weight;
  lo.fsc_weight = options.no_fsc ? 0.0 : options.fsc_weight;
  lo.nsc_weight = options.no_nsc ? 0.0 : options.nsc_weight;
  if (options.photometric_only) {
    lo.depth_weight = lo.smoothness_weight = lo.fsc_weight = lo.nsc_weight = 0.0;
  }

  TrainDataOptions dopt;
  dopt.inputs = options.inputs;
  dopt.maps = options.maps;
  dopt.supervised = options.supervised;
  dopt.width = config.input_width;
  dopt.height = config.input_height;
  dopt.up_in_world = options.up_in_world;
  dopt.reproject.max_depth = config.max_depth;
  dopt.prior_occluders.source = OccluderMaskSourceFromString(options.prior_masks);
  if (dopt.prior_occluders.source == OccluderMaskSource::kDetector)
    throw InputError("--prior-masks: the detector is not available in training (use appearance, gt or none)");
  dopt.flow = lo.fsc_weight > 0 && !topt.supervised;
  TrainDataset dataset(dopt);

  const int64_t per_epoch = (int64_t(dataset.size()) + options.batch - 1) / options.batch;
  topt.total_steps = options.steps > 0 ? options.steps : per_epoch * options.epochs;
  Trainer trainer(config, topt, options.seed);
  if (init) {
    // Fine-tuning (e.g. the shipped model on a venue's own recording).
    if (!(init_config == config))
      throw InputError(options.init.string(), 0, "--init model has another architecture than --size asks for");
    torch::NoGradGuard no_grad;
    auto params = trainer.net()->named_parameters(true);
    for (const auto& p : (*init)->named_parameters(true)) params[p.key()].copy_(p.value());
    auto buffers = trainer.net()->named_buffers(true);
    for (const auto& b : (*init)->named_buffers(true)) buffers[b.key()].copy_(b.value());
  }
  if (!options.resume.empty()) trainer.LoadCheckpoint(options.resume);

  const fs::path log_path = options.log.empty() ? fs::path(options.out.string() + ".loss.csv") : options.log;
  if (log_path.has_parent_path()) fs::create_directories(log_path.parent_path());
  std::ofstream log(log_path, options.resume.empty() ? std::ios::trunc : std::ios::app);
  if (!log) throw InputError(log_path.string(), 0, "cannot write the loss log");
  if (options.resume.empty()) log << "step,lr,total,depth,photometric,smoothness,fsc,nsc,supervised,seconds\n";
  const fs::path checkpoint = options.out.parent_path() / (options.out.stem().string() + ".ckpt.pt");

  TrainNetworkReport report;
  report.frames = int64_t(dataset.num_frames());
  report.samples = int64_t(dataset.size());
  report.sequences = int64_t(dataset.num_sequences());
  RunningMean first, last;
  BatchLoader loader(dataset, options.batch, options.loader_threads, options.seed);
  // Skip the batches a resumed run has already seen, so the order stays the seeded one.
  for (int64_t i = 0; i < trainer.step(); ++i) loader.Next();
  ProgressBar bar("train", size_t(topt.total_steps - trainer.step()));
  while (trainer.step() < topt.total_steps) {
    const TrainBatch batch = MakeBatch(loader.Next(), topt.supervised);
    const double lr = trainer.learning_rate();
    const LossTerms t = trainer.Step(batch);
    if (!std::isfinite(t.total))
      throw std::runtime_error(fmt::format("training diverged at step {} (loss {}); lower --lr", trainer.step(), t.total));
    if (first.window.size() < 50) first.Add(t);
    last.Add(t);
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    log << fmt::format("{},{:.3g},{:.6f},{:.6f},{:.6f},{:.6f},{:.6f},{:.6f},{:.6f},{:.1f}\n", trainer.step(), lr,
                       t.total, t.depth, t.photometric, t.smoothness, t.fsc, t.nsc, t.supervised, secs);
    log.flush();
    if (trainer.step() % options.checkpoint_every == 0) trainer.SaveCheckpoint(checkpoint);
    bar.Tick();
    if (options.time_limit_s > 0 && secs > options.time_limit_s) break;
  }
  bar.Finish();
  report.steps = trainer.step();
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const LossTerms m = last.Mean();
  report.total = m.total; report.depth = m.depth; report.photometric = m.photometric;
  report.smoothness = m.smoothness; report.fsc = m.fsc; report.nsc = m.nsc; report.supervised = m.supervised;
  report.first_total = first.Mean().total;

  nlohmann::json training = {
      {"steps", report.steps}, {"batch", options.batch}, {"learning_rate", options.learning_rate},
      {"seconds", report.seconds}, {"samples", report.samples}, {"sequences", report.sequences},
      {"supervised", topt.supervised}, {"planned_steps", topt.total_steps},
      {"weights", {{"depth", lo.depth_weight}, {"photometric", lo.photometric_weight},
                   {"smoothness", lo.smoothness_weight}, {"fsc", lo.fsc_weight}, {"nsc", lo.nsc_weight}}},
      {"final_loss", report.total}, {"inputs", PathStrings(options.inputs)}, {"maps", PathStrings(options.maps)},
      {"seed", options.seed}, {"init", options.init.string()}};
  SaveCompletionNet(trainer.net(), options.out, nlohmann::json{{"training", training}});
  // The written pair must load through the same path `dnd depth` uses.
  CompletionOptions copt;
  copt.model_path = options.out.string();
  CreateNetworkCompleter(copt);
  return report;
}

}  // namespace dnd
