#include "depth/network/trainer.h"

#include <fmt/format.h>

#include "core/error.h"
#include "depth/network/model_io.h"

namespace dnd {
namespace F = torch::nn::functional;

bool TrainerOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(learning_rate > 0)) return fail("learning rate must be > 0");
  if (total_steps < 1) return fail("need at least one training step");
  if (num_scales < 1 || num_scales > 4) return fail("num_scales must be in [1, 4]");
  const auto& l = loss;
  if (l.depth_weight < 0 || l.photometric_weight < 0 || l.smoothness_weight < 0 || l.fsc_weight < 0 ||
      l.nsc_weight < 0)
    return fail("loss weights must be >= 0");
  return true;
}

Trainer::Trainer(const NetworkConfig& config, const TrainerOptions& options, uint64_t seed)
    : config_(config), options_(options), net_(nullptr) {
  std::string why;
  if (!options.Check(&why)) throw InputError("training options: " + why);
  if (!config.Check(&why)) throw InputError("network: " + why);
  torch::manual_seed(seed);
  net_ = CompletionNet(config);
  optimizer_ = std::make_unique<torch::optim::Adam>(
      net_->parameters(),
      torch::optim::AdamOptions(options.learning_rate).betas(std::make_tuple(0.9, 0.999)));
}

double Trainer::learning_rate() const {
  return options_.learning_rate * (step_ >= options_.total_steps / 2 ? 0.5 : 1.0);
}

void Trainer::UpdateLearningRate() {
  for (auto& group : optimizer_->param_groups())
    static_cast<torch::optim::AdamOptions&>(group.options()).lr(learning_rate());
}

torch::Tensor Trainer::Losses(const TrainBatch& batch, LossTerms* terms) {
  const auto& lo = options_.loss;
  const int64_t h = batch.image.size(2), w = batch.image.size(3);
  const auto outputs = net_->forward(batch.image, batch.sparse_depth);
  const torch::Tensor not_person = (batch.person_ids <= 0).to(torch::kFloat);
  auto up = [&](const torch::Tensor& d) {
    if (d.size(2) == h) return d;
    return F::interpolate(d, F::InterpolateFuncOptions()
                                 .size(std::vector<int64_t>{h, w})
                                 .mode(torch::kBilinear)
                                 .align_corners(false));
  };
  torch::Tensor total = torch::zeros({});
  const int scales = options_.num_scales;
  if (options_.supervised) {
    torch::Tensor sup = torch::zeros({});
    const torch::Tensor ones = torch::ones_like(not_person);
    for (int s = 0; s < scales; ++s) sup = sup + SparseDepthLoss(up(outputs[s]), batch.gt_depth, ones);
    sup = sup / scales;
    terms->supervised = sup.item<double>();
    terms->total = terms->supervised;
    return sup;
  }
  torch::Tensor depth_l = torch::zeros({}), photo_l = torch::zeros({}), smooth_l = torch::zeros({});
  for (int s = 0; s < scales; ++s) {
    // Monodepth2: coarse outputs are upsampled and scored at full resolution.
    const torch::Tensor d = up(outputs[s]);
    if (lo.depth_weight > 0) depth_l = depth_l + SparseDepthLoss(d, batch.sparse_depth, not_person);
    if (lo.photometric_weight > 0)
      photo_l = photo_l + PhotometricLoss(batch.image, batch.source_images, batch.source_from_target, d,
                                          batch.K, batch.person_ids, lo.ssim_alpha);
    if (lo.smoothness_weight > 0) {
      const auto& ds = outputs[s];
      const torch::Tensor img =
          ds.size(2) == h ? batch.image
                          : F::interpolate(batch.image, F::InterpolateFuncOptions()
                                                            .size(std::vector<int64_t>{ds.size(2), ds.size(3)})
                                                            .mode(torch::kArea));
      smooth_l = smooth_l + SmoothnessLoss(ds, img) / double(1 << s);
    }
  }
  depth_l = depth_l / scales;
  photo_l = photo_l / scales;
  smooth_l = smooth_l / scales;
  torch::Tensor fsc_l = torch::zeros({}), nsc_l = torch::zeros({});
  const bool has_people = batch.person_ids.max().item<float>() > 0;
  if (lo.fsc_weight > 0 && has_people && !batch.flow_to_source.empty()) {
    for (size_t i = 0; i < batch.source_images.size(); ++i) {
      torch::Tensor source_depth;
      {
        // The neighbour's prediction is the shape reference: no gradient through it.
        torch::NoGradGuard no_grad;
        source_depth = net_->forward(batch.source_images[i], batch.source_sparse_depth[i])[0];
      }
      fsc_l = fsc_l + FscLoss(outputs[0], source_depth, batch.flow_to_source[i], batch.image,
                              batch.source_images[i], batch.person_ids, lo);
    }
    fsc_l = fsc_l / double(batch.source_images.size());
  }
  if (lo.nsc_weight > 0 && has_people)
    nsc_l = NscLoss(outputs[0], batch.K, batch.up_in_cam, batch.person_ids, lo, batch.floor_in_cam);
  total = lo.depth_weight * depth_l + lo.photometric_weight * photo_l + lo.smoothness_weight * smooth_l +
          lo.fsc_weight * fsc_l + lo.nsc_weight * nsc_l;
  terms->depth = depth_l.item<double>();
  terms->photometric = photo_l.item<double>();
  terms->smoothness = smooth_l.item<double>();
  terms->fsc = fsc_l.item<double>();
  terms->nsc = nsc_l.item<double>();
  terms->total = total.item<double>();
  return total;
}

LossTerms Trainer::Step(const TrainBatch& batch) {
  UpdateLearningRate();
  net_->train();
  LossTerms terms;
  optimizer_->zero_grad();
  torch::Tensor loss = Losses(batch, &terms);
  if (loss.requires_grad()) {
    loss.backward();
    optimizer_->step();
  }
  ++step_;
  return terms;
}

LossTerms Trainer::Evaluate(const TrainBatch& batch) {
  torch::NoGradGuard no_grad;
  net_->eval();
  LossTerms terms;
  Losses(batch, &terms);
  return terms;
}

void Trainer::SaveCheckpoint(const fs::path& path) const {
  SaveCompletionNet(net_, path, nlohmann::json{{"checkpoint_step", step_}});
  const std::string optim = path.string() + ".optim";
  torch::save(*optimizer_, optim + ".tmp");
  fs::rename(optim + ".tmp", optim);
}

void Trainer::LoadCheckpoint(const fs::path& path) {
  NetworkConfig config;
  CompletionNet loaded = LoadCompletionNet(path, &config);
  if (config != config_)
    throw InputError(path.string(), 0, "checkpoint has another architecture than the one requested");
  const fs::path json_path = ModelJsonPath(path);
  const auto json = nlohmann::json::parse(ReadTextFile(json_path));
  if (!json.contains("checkpoint_step")) throw InputError(json_path.string(), 0, "not a checkpoint (no checkpoint_step)");
  net_ = loaded;
  optimizer_ = std::make_unique<torch::optim::Adam>(
      net_->parameters(),
      torch::optim::AdamOptions(options_.learning_rate).betas(std::make_tuple(0.9, 0.999)));
  const std::string optim = path.string() + ".optim";
  if (!fs::exists(optim)) throw InputError(optim, 0, "optimiser state of the checkpoint not found");
  try {
    torch::load(*optimizer_, optim);
  } catch (const c10::Error& e) {
    throw InputError(optim, 0, std::string("cannot read optimiser state: ") + e.what_without_backtrace());
  }
  step_ = json.at("checkpoint_step").get<int64_t>();
}

}  // namespace dnd
