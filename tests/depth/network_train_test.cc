// A tiny training run on synthetic tensors (the loss must fall), and checkpoint
// resume (depth/network/trainer.h).
#include <gtest/gtest.h>

#include "core/error.h"
#include "depth/network/trainer.h"
#include "tests/depth/network_test_scenes.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

constexpr int kW = 128, kH = 96;
constexpr double kF = 100;

NetworkConfig TinyConfig() {
  NetworkConfig c = NetworkConfig::ForSize("small");
  c.input_width = kW;
  c.input_height = kH;
  return c;
}

// Two textured slanted planes, each seen from a target and two neighbours; a
// sparse prior on every 6th pixel; a "person" patch with zero flow.
TrainBatch MakeBatch() {
  TrainBatch b;
  std::vector<torch::Tensor> img, sparse, ids, K, up;
  std::array<std::vector<torch::Tensor>, 2> simg, ssparse, pose, flow;
  int k = 0;
  for (const Eigen::Vector3d& n : {Eigen::Vector3d(-0.3, 0.1, 1.0), Eigen::Vector3d(0.2, -0.4, 1.0)}) {
    torch::Tensor t_img, t_depth;
    test::RenderPlane(Eigen::Matrix4d::Identity(), kW, kH, kF, n, 4.0, &t_img, &t_depth);
    auto prior = torch::zeros_like(t_depth);
    prior.slice(2, 0, kH, 6).slice(3, k, kW, 6).copy_(t_depth.slice(2, 0, kH, 6).slice(3, k, kW, 6));
    auto person = torch::zeros_like(t_depth);
    person.slice(2, 30, 60).slice(3, 50, 70).fill_(1.0);
    img.push_back(t_img);
    sparse.push_back(prior * (person <= 0));
    ids.push_back(person);
    K.push_back(test::MakeK(kW, kH, kF));
    up.push_back(torch::tensor({0.f, -1.f, 0.f}).view({1, 3}));
    int s = 0;
    for (double dx : {-0.2, 0.25}) {
      Eigen::Matrix4d source_from_target = Eigen::Matrix4d::Identity();
      source_from_target.block<3, 1>(0, 3) = Eigen::Vector3d(dx, 0.05, 0.1);
      torch::Tensor s_img, s_depth;
      test::RenderPlane(source_from_target, kW, kH, kF, n, 4.0, &s_img, &s_depth);
      simg[s].push_back(s_img);
      ssparse[s].push_back(torch::zeros_like(s_depth));
      pose[s].push_back(test::PoseTensor(source_from_target));
      flow[s].push_back(torch::zeros({1, 2, kH, kW}));
      ++s;
    }
    ++k;
  }
  b.image = torch::cat(img);
  b.sparse_depth = torch::cat(sparse);
  b.person_ids = torch::cat(ids);
  b.K = torch::cat(K);
  b.up_in_cam = torch::cat(up);
  for (int s = 0; s < 2; ++s) {
    b.source_images.push_back(torch::cat(simg[s]));
    b.source_sparse_depth.push_back(torch::cat(ssparse[s]));
    b.source_from_target.push_back(torch::cat(pose[s]));
    b.flow_to_source.push_back(torch::cat(flow[s]));
  }
  return b;
}

TEST(NetworkTrain, TinyRunLossFalls) {
  const TrainBatch batch = MakeBatch();
  TrainerOptions options;
  options.learning_rate = 1e-3;
  options.total_steps = 40;
  options.num_scales = 2;
  Trainer trainer(TinyConfig(), options, 5);
  std::vector<double> losses;
  for (int i = 0; i < options.total_steps; ++i) {
    const LossTerms t = trainer.Step(batch);
    ASSERT_TRUE(std::isfinite(t.total));
    losses.push_back(t.total);
  }
  const double first = (losses[0] + losses[1] + losses[2]) / 3;
  const double last = (losses[37] + losses[38] + losses[39]) / 3;
  EXPECT_LT(last, 0.8 * first) << "first " << first << " last " << last;
  EXPECT_EQ(trainer.step(), 40);
  EXPECT_DOUBLE_EQ(trainer.learning_rate(), 0.5e-3);  // halved at half of training
}

TEST(NetworkTrain, CheckpointResumesSameState) {
  const TrainBatch batch = MakeBatch();
  TrainerOptions options;
  options.total_steps = 10;
  options.num_scales = 1;
  options.loss.fsc_weight = 0;  // keep it quick
  Trainer a(TinyConfig(), options, 3);
  for (int i = 0; i < 3; ++i) a.Step(batch);
  const fs::path dir = test::MakeTempDir("net_ckpt");
  a.SaveCheckpoint(dir / "c.ckpt.pt");
  Trainer b(TinyConfig(), options, 99);
  b.LoadCheckpoint(dir / "c.ckpt.pt");
  EXPECT_EQ(b.step(), 3);
  // Same state: one more identical step gives the same weights.
  a.Step(batch);
  b.Step(batch);
  torch::NoGradGuard no_grad;
  a.net()->eval();
  b.net()->eval();
  const auto da = a.net()->forward(batch.image, batch.sparse_depth)[0];
  const auto db = b.net()->forward(batch.image, batch.sparse_depth)[0];
  EXPECT_LT((da - db).abs().max().item<double>(), 1e-4);
  // Another architecture is refused.
  NetworkConfig other = TinyConfig();
  other.width = 8;
  Trainer c(other, options, 1);
  EXPECT_THROW(c.LoadCheckpoint(dir / "c.ckpt.pt"), InputError);
}

TEST(NetworkTrain, SupervisedUpperBoundUsesGroundTruth) {
  TrainBatch batch = MakeBatch();
  batch.gt_depth = torch::full_like(batch.sparse_depth, 3.0);
  TrainerOptions options;
  options.supervised = true;
  options.learning_rate = 1e-3;
  options.total_steps = 15;
  options.num_scales = 1;
  Trainer trainer(TinyConfig(), options, 2);
  const double first = trainer.Step(batch).supervised;
  double last = first;
  for (int i = 1; i < 15; ++i) last = trainer.Step(batch).supervised;
  EXPECT_GT(first, 0.5);
  EXPECT_LT(last, 0.5 * first);
}

}  // namespace
}  // namespace dnd
