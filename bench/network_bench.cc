// Completion-network latency on the CPU (DESIGN.md §8: <= 40 ms per frame on 2
// threads at the default model's resolution). Prints JSON: the raw network forward
// per size at 320x240 and 640x480, the whole NetworkCompleter on a 640x480 frame
// (resize, forward at the model's internal size, resize, scale check), and the
// IP-Basic baseline on the same frame, measured in the same run.
#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <iostream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <torch/torch.h>

#include "core/fs.h"
#include "depth/completion.h"
#include "depth/network/completion_net.h"
#include "depth/network/model_io.h"
#include "depth/network/network_completer.h"
#include "core/runtime_tuning.h"

namespace {

template <typename F>
double MedianMs(F&& f, int warmup, int runs) {
  for (int i = 0; i < warmup; ++i) f();
  std::vector<double> ms;
  for (int i = 0; i < runs; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    f();
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  std::nth_element(ms.begin(), ms.begin() + ms.size() / 2, ms.end());
  return ms[ms.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  dnd::TuneRuntimeForInference(argv);
  using namespace dnd;
  if (argc > 1 && (std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h")) {
    std::cout << "usage: network_bench [THREADS=2] [RUNS=10]  (prints JSON)\n";
    return 0;
  }
  const int threads = argc > 1 ? std::atoi(argv[1]) : 2;
  const int runs = argc > 2 ? std::atoi(argv[2]) : 10;
  if (threads < 1 || runs < 1 || argc > 3) {
    std::cerr << "network_bench: THREADS and RUNS must be positive integers (usage: network_bench [THREADS] [RUNS])\n";
    return 2;
  }
  torch::set_num_threads(threads);
  cv::setNumThreads(threads);
  nlohmann::json out = {{"threads", threads}, {"runs", runs},
                        {"omp_wait_policy", OpenMpWaitPolicy()}};

  for (const std::string size : {"small", "base"}) {
    NetworkConfig config = NetworkConfig::ForSize(size);
    torch::manual_seed(1);
    CompletionNet net(config);
    net->eval();
    int64_t params = 0;
    for (const auto& p : net->parameters()) params += p.numel();
    nlohmann::json entry = {{"parameters", params}};
    // The default NCHW layout, then channels-last (what NetworkCompleter runs).
    for (const bool channels_last : {false, true}) {
      if (channels_last) ToChannelsLast(*net);
      for (auto [w, h] : {std::pair<int, int>{320, 240}, {640, 480}}) {
        auto rgb = torch::rand({1, 3, h, w});
        auto sparse = torch::rand({1, 1, h, w}) * (torch::rand({1, 1, h, w}) > 0.95) * 10;
        if (channels_last) rgb = ChannelsLastInput(rgb), sparse = ChannelsLastInput(sparse);
        torch::NoGradGuard no_grad;
        entry[std::to_string(w) + "x" + std::to_string(h) + (channels_last ? "_channels_last_ms" : "_ms")] =
            MedianMs([&] { net->forward(rgb, sparse); }, 2, runs);
      }
    }
    out["network_forward"][size] = entry;
  }

  // A 640x480 frame with a 5 % prior, completed end to end.
  cv::Mat image(480, 640, CV_8UC3), prior(480, 640, CV_32F, cv::Scalar(0));
  cv::randu(image, 0, 255);
  cv::RNG rng(3);
  for (int i = 0; i < 640 * 480 / 20; ++i) prior.at<float>(rng.uniform(0, 480), rng.uniform(0, 640)) = float(rng.uniform(1.0, 9.0));
  CompletionInput input;
  input.image = image;
  input.sparse_depth = prior;
  input.camera = Camera::Pinhole(640, 480, 525, 525, 319.5, 239.5);

  CompletionOptions options;
  options.threads = threads;
  std::string model = "shipped default";
  std::unique_ptr<DepthCompleter> completer;
  try {
    completer = CreateNetworkCompleter(options);
  } catch (const std::exception&) {
    // No shipped model in this checkout: time an untrained small one.
    const fs::path tmp = fs::temp_directory_path() / "dnd_network_bench_model.pt";
    torch::manual_seed(1);
    CompletionNet net(NetworkConfig::ForSize("small"));
    SaveCompletionNet(net, tmp);
    options.model_path = tmp.string();
    model = "untrained small";
    completer = CreateNetworkCompleter(options);
  }
  out["network_completer_640x480"] = {{"model", model},
                                      {"ms", MedianMs([&] { completer->Complete(input); }, 2, runs)}};
  CompletionOptions ip;
  ip.method = CompletionMethod::kIpBasic;
  ip.threads = threads;
  auto baseline = DepthCompleter::Create(ip);
  out["baseline_ipbasic_640x480"] = {{"ms", MedianMs([&] { baseline->Complete(input); }, 2, runs)}};
  std::cout << out.dump(2) << std::endl;
  return 0;
}
