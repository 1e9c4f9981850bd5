// The completion network's save/load contract (weights + architecture JSON,
// checked at load) and the inference backend behind DepthCompleter.
#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "core/error.h"
#include "depth/network/completion_net.h"
#include "depth/network/model_io.h"
#include "depth/network/network_completer.h"
#include "depth/network/network_input.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

NetworkConfig TinyConfig() {
  NetworkConfig c = NetworkConfig::ForSize("small");
  c.input_width = 128;
  c.input_height = 96;
  return c;
}

fs::path SaveRandomModel(const fs::path& dir, const NetworkConfig& config, uint64_t seed = 7) {
  torch::manual_seed(seed);
  CompletionNet net(config);
  net->eval();
  const fs::path path = dir / "model.pt";
  SaveCompletionNet(net, path);
  return path;
}

void EditJson(const fs::path& model, const std::function<void(nlohmann::json&)>& edit) {
  const fs::path p = ModelJsonPath(model);
  auto j = nlohmann::json::parse(ReadTextFile(p));
  edit(j);
  WriteTextFile(p, j.dump());
}

TEST(NetworkModel, OutputsAreMultiScaleAndInRange) {
  const NetworkConfig c = TinyConfig();
  torch::manual_seed(1);
  CompletionNet net(c);
  net->eval();
  torch::NoGradGuard no_grad;
  const auto outs = net->forward(torch::rand({2, 3, 96, 128}), torch::rand({2, 1, 96, 128}) * 5);
  ASSERT_EQ(outs.size(), 4u);
  for (int s = 0; s < 4; ++s) {
    EXPECT_EQ(outs[s].size(0), 2);
    EXPECT_EQ(outs[s].size(2), 96 >> s);
    EXPECT_EQ(outs[s].size(3), 128 >> s);
    EXPECT_GE(outs[s].min().item<double>(), c.min_depth * 0.999);
    EXPECT_LE(outs[s].max().item<double>(), c.max_depth * 1.001);
  }
  // Inference's finest-only output is the same full-resolution map.
  torch::manual_seed(5);
  const torch::Tensor rgb = torch::rand({1, 3, 96, 128}), sparse = torch::rand({1, 1, 96, 128}) * 5;
  const auto all = net->forward(rgb, sparse);
  const auto finest = net->forward(rgb, sparse, /*all_scales=*/false);
  ASSERT_EQ(finest.size(), 1u);
  EXPECT_LT((finest[0] - all[0]).abs().max().item<double>(), 1e-6);
  // The depth branch on its own thread gives the same outputs, every scale.
  TaskThreads depth_thread(1);
  const auto overlapped = net->forward(rgb, sparse, /*all_scales=*/true, &depth_thread);
  ASSERT_EQ(overlapped.size(), all.size());
  for (size_t s = 0; s < all.size(); ++s) EXPECT_LT((overlapped[s] - all[s]).abs().max().item<double>(), 1e-6);
}

TEST(NetworkModel, DepthBranchThreadGivesTheSameGradients) {
  torch::manual_seed(4);
  CompletionNet net(TinyConfig());
  net->train();
  {
    // Untrained heads are zero, which would zero every gradient upstream.
    torch::NoGradGuard no_grad;
    for (auto& head : net->heads) head->weight.normal_(0.0, 0.1);
  }
  const torch::Tensor rgb = torch::rand({1, 3, 96, 128}), sparse = torch::rand({1, 1, 96, 128}) * 5;
  auto depth_encoder_grad = [&](TaskThreads* thread) {
    net->zero_grad();
    net->forward(rgb, sparse, /*all_scales=*/true, thread)[0].mean().backward();
    return net->depth_conv1->parameters()[0].grad().clone();
  };
  const torch::Tensor serial = depth_encoder_grad(nullptr);
  TaskThreads depth_thread(1);
  const torch::Tensor overlapped = depth_encoder_grad(&depth_thread);
  // The depth encoder's weights get their gradients through tensors made on the other thread.
  EXPECT_GT(serial.abs().sum().item<double>(), 0.0);
  EXPECT_LT((overlapped - serial).abs().max().item<double>(), 1e-6 * (1 + serial.abs().max().item<double>()));
}

TEST(NetworkModel, SaveLoadRoundTripGivesSameOutputs) {
  const fs::path dir = test::MakeTempDir("net_roundtrip");
  const NetworkConfig c = TinyConfig();
  torch::manual_seed(11);
  CompletionNet net(c);
  net->eval();
  const fs::path path = dir / "m.pt";
  SaveCompletionNet(net, path, {{"note", "test"}});
  NetworkConfig loaded_config;
  CompletionNet loaded = LoadCompletionNet(path, &loaded_config);
  EXPECT_EQ(loaded_config, c);
  torch::NoGradGuard no_grad;
  const auto rgb = torch::rand({1, 3, 96, 128}), sparse = torch::rand({1, 1, 96, 128}) * 4;
  const auto a = net->forward(rgb, sparse)[0], b = loaded->forward(rgb, sparse)[0];
  EXPECT_LT((a - b).abs().max().item<double>(), 1e-6);
}

TEST(NetworkModel, ArchitectureMismatchIsRefused) {
  const fs::path dir = test::MakeTempDir("net_mismatch");
  const fs::path path = SaveRandomModel(dir, TinyConfig());
  EditJson(path, [](nlohmann::json& j) { j["width"] = 32; });
  EXPECT_THROW(LoadCompletionNet(path), InputError);
  EditJson(path, [](nlohmann::json& j) { j["width"] = 16; j["blocks"] = {3, 4, 6, 3}; });
  EXPECT_THROW(LoadCompletionNet(path), InputError);
  EditJson(path, [](nlohmann::json& j) { j["blocks"] = {2, 2, 2, 2}; j["format"] = "something-else"; });
  EXPECT_THROW(LoadCompletionNet(path), InputError);
  EditJson(path, [](nlohmann::json& j) { j["format"] = kNetworkFormat; });
  EXPECT_NO_THROW(LoadCompletionNet(path));
  fs::remove(ModelJsonPath(path));
  EXPECT_THROW(LoadCompletionNet(path), InputError);
  EXPECT_THROW(LoadCompletionNet(dir / "missing.pt"), InputError);
}

TEST(NetworkCompleter, DenseMetricOutputAtCameraSizeWithScaleCheck) {
  const fs::path dir = test::MakeTempDir("net_completer");
  NetworkConfig config = TinyConfig();
  config.output = "log_depth";  // untrained: ~1.4 m everywhere, far from the prior
  const fs::path path = SaveRandomModel(dir, config);
  CompletionOptions options;
  options.model_path = path.string();
  auto completer = CreateNetworkCompleter(options);
  EXPECT_EQ(completer->Name(), "network");
  CompletionInput input;
  input.image = cv::Mat(150, 200, CV_8UC3);
  cv::randu(input.image, 0, 255);
  input.sparse_depth = cv::Mat(150, 200, CV_32F, cv::Scalar(0));
  for (int y = 0; y < 150; y += 5)
    for (int x = 0; x < 200; x += 5) input.sparse_depth.at<float>(y, x) = 6.0f;
  input.camera = Camera::Pinhole(200, 150, 150, 150, 99.5, 74.5);
  const cv::Mat depth = completer->Complete(input);
  ASSERT_EQ(depth.type(), CV_32F);
  ASSERT_EQ(depth.size(), input.image.size());
  double lo, hi;
  cv::minMaxLoc(depth, &lo, &hi);
  EXPECT_GE(lo, options.min_depth);
  EXPECT_LE(hi, options.max_depth);
  EXPECT_EQ(cv::countNonZero(depth > 0), depth.rows * depth.cols);  // dense
  // An untrained net is far from the 6 m prior: the scale check brings its median there.
  std::vector<float> values(depth.begin<float>(), depth.end<float>());
  std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
  EXPECT_NEAR(values[values.size() / 2], 6.0, 6.0 * 0.3);
}

// The prediction is fused with the metric prior: prior pixels that agree with it
// (here 6.5 m against a prediction scaled to about 6 m) pull it onto the map, while
// those that disagree (12 m: a stale map or a missed occluder) are left alone.
TEST(NetworkCompleter, FusionPullsThePredictionOntoAgreeingPriorPixels) {
  const fs::path dir = test::MakeTempDir("net_fusion");
  NetworkConfig config = TinyConfig();
  config.output = "log_depth";
  const fs::path path = SaveRandomModel(dir, config);
  CompletionInput input;
  input.image = cv::Mat(150, 200, CV_8UC3);
  cv::randu(input.image, 0, 255);
  input.sparse_depth = cv::Mat(150, 200, CV_32F, cv::Scalar(0));
  const cv::Rect agree(20, 20, 50, 50), disagree(120, 70, 50, 50);
  for (int y = 0; y < 150; y += 3)
    for (int x = 0; x < 200; x += 3)
      input.sparse_depth.at<float>(y, x) = agree.contains({x, y}) ? 6.5f : disagree.contains({x, y}) ? 12.0f : 6.0f;
  input.camera = Camera::Pinhole(200, 150, 150, 150, 99.5, 74.5);
  auto error_at_prior = [&](const cv::Mat& depth, const cv::Rect& box) {
    double sum = 0;
    int n = 0;
    for (int y = box.y; y < box.y + box.height; ++y)
      for (int x = box.x; x < box.x + box.width; ++x)
        if (const float p = input.sparse_depth.at<float>(y, x); p > 0) sum += std::abs(depth.at<float>(y, x) - p) / p, ++n;
    return sum / n;
  };
  CompletionOptions options;
  options.model_path = path.string();
  const cv::Mat fused = CreateNetworkCompleter(options)->Complete(input);
  options.fuse_max_disagreement = 0;
  const cv::Mat raw = CreateNetworkCompleter(options)->Complete(input);
  EXPECT_LT(error_at_prior(fused, agree), 0.02);
  EXPECT_LT(error_at_prior(fused, agree), 0.5 * error_at_prior(raw, agree));
  // The 12 m patch is no inlier: the fused output there stays the prediction's.
  EXPECT_NEAR(error_at_prior(fused, disagree), error_at_prior(raw, disagree), 0.05);
  EXPECT_GT(error_at_prior(fused, disagree), 0.3);
  options.fuse_max_disagreement = -1;
  EXPECT_THROW(CreateNetworkCompleter(options), InputError);
}

TEST(NetworkCompleter, BadInputAndMissingModelThrow) {
  const fs::path dir = test::MakeTempDir("net_completer_bad");
  CompletionOptions options;
  options.model_path = (dir / "nothing.pt").string();
  EXPECT_THROW(CreateNetworkCompleter(options), InputError);
  options.model_path = SaveRandomModel(dir, TinyConfig()).string();
  auto completer = CreateNetworkCompleter(options);
  CompletionInput input;
  input.image = cv::Mat(96, 128, CV_8UC3, cv::Scalar(100, 100, 100));
  input.sparse_depth = cv::Mat(50, 50, CV_32F, cv::Scalar(0));
  EXPECT_THROW(completer->Complete(input), InputError);
}

TEST(NetworkModel, UntrainedResidualNetReturnsFilledPrior) {
  torch::manual_seed(2);
  CompletionNet net(TinyConfig());
  net->eval();
  auto sparse = torch::zeros({1, 1, 96, 128});
  sparse.slice(2, 0, 96, 4).slice(3, 0, 64, 4).fill_(3.0);
  sparse.slice(2, 0, 96, 4).slice(3, 64, 128, 4).fill_(5.0);
  torch::NoGradGuard no_grad;
  const auto out = net->forward(torch::rand({1, 3, 96, 128}), sparse)[0];
  const auto fill = PushPullFill(sparse, 0.1, 20.0);
  EXPECT_LT((out - fill).abs().max().item<double>(), 1e-5);
  // The fill keeps the prior, is dense and stays within the prior's range.
  EXPECT_LT((fill - sparse).abs().masked_select(sparse > 0).max().item<double>(), 1e-5);
  EXPECT_GE(fill.min().item<double>(), 3.0 - 1e-4);
  EXPECT_LE(fill.max().item<double>(), 5.0 + 1e-4);
  EXPECT_NEAR(fill[0][0][50][10].item<double>(), 3.0, 0.05);
  EXPECT_NEAR(fill[0][0][50][120].item<double>(), 5.0, 0.05);
  // No prior at all: the geometric middle of the range.
  const auto empty = PushPullFill(torch::zeros({1, 1, 96, 128}), 0.1, 20.0);
  EXPECT_NEAR(empty.mean().item<double>(), std::sqrt(2.0), 1e-4);
}

TEST(NetworkInput, SparseResizeKeepsNearestPointAndInventsNothing) {
  cv::Mat d(4, 4, CV_32F, cv::Scalar(0));
  d.at<float>(0, 0) = 5;
  d.at<float>(1, 1) = 3;  // same 2x2 cell: nearest wins
  d.at<float>(3, 2) = 7;
  const cv::Mat r = ResizeSparseDepth(d, cv::Size(2, 2));
  EXPECT_FLOAT_EQ(r.at<float>(0, 0), 3);
  EXPECT_FLOAT_EQ(r.at<float>(1, 1), 7);
  EXPECT_EQ(r.at<float>(0, 1), 0);
  EXPECT_EQ(r.at<float>(1, 0), 0);
}

}  // namespace
}  // namespace dnd
