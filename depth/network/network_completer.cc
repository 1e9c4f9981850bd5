// The learned completion backend behind DepthCompleter: libtorch stays inside
// this file (STYLE.md §8). The model runs at its fixed internal resolution; the
// prediction is resized to the camera's and checked against the prior's scale.
#include "depth/network/network_completer.h"

#include <algorithm>
#include <cstdlib>
#include <vector>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>
#include <torch/torch.h>

#include "core/error.h"
#include "core/fs.h"
#include "core/task_threads.h"
#include "depth/network/model_io.h"
#include "depth/network/network_input.h"
#include "depth/network/tensor_convert.h"
#include "depth/people/ground_contact.h"
#include "fusion/prior_fusion.h"

namespace dnd {

fs::path DefaultModelPath() { return ShippedModelPath("dnd_small.pt", "DND_MODEL"); }

namespace {

// A prediction whose median ratio to the prior is outside this band is rescaled:
// the prior is metric by construction, and a network trained on another venue can
// be off by a global scale while its shape is right.
constexpr double kMaxScaleDeviation = 1.25;
constexpr int kMinPriorPixelsForScale = 50;

class NetworkCompleter final : public DepthCompleter {
 public:
  explicit NetworkCompleter(const CompletionOptions& options) : options_(options), net_(nullptr) {
    std::string why;
    if (!options.Check(&why)) throw InputError("completion options: " + why);
    path_ = options.model_path.empty() ? DefaultModelPath() : fs::path(options.model_path);
    net_ = LoadCompletionNet(path_, &config_);
    ToChannelsLast(*net_);
    if (options.threads > 0) torch::set_num_threads(options.threads);
  }

  std::string Name() const override { return "network"; }

  cv::Mat Run(const CompletionInput& input, std::vector<PersonDepth>* people) override {
    if (input.image.empty() || input.image.type() != CV_8UC3)
      throw InputError("network completion needs an 8-bit BGR image");
    if (input.sparse_depth.empty() || input.sparse_depth.type() != CV_32F ||
        input.sparse_depth.size() != input.image.size())
      throw InputError(fmt::format("sparse depth must be CV_32F {}x{} like the image",
                                   input.image.cols, input.image.rows));
    GroundContactOptions contact;
    contact.people = options_.people;
    contact.min_depth = options_.min_depth;
    contact.max_depth = options_.max_depth;
    const bool paint_people = options_.people.painting.depth == PeopleDepth::kContact && !input.person_mask.empty();
    if (!paint_people) return CompleteChecked(input, contact, false, nullptr);
    CompletionInput cleaned = input;
    std::vector<PersonContact> refuted;
    RestoreRefutedOccluders(&cleaned, contact, &refuted);
    GroundContactReport report;
    cv::Mat depth = CompleteChecked(cleaned, contact, true, &report);
    report.people.insert(report.people.end(), refuted.begin(), refuted.end());
    if (people) *people = PersonDepths(report);
    return depth;
  }

 private:
  cv::Mat CompleteChecked(const CompletionInput& input, const GroundContactOptions& contact, bool paint_people,
                          GroundContactReport* report) {
    const cv::Size net_size(config_.input_width, config_.input_height);
    cv::Mat prior = input.sparse_depth.clone();
    if (!input.person_mask.empty()) RemovePriorInsideMask(&prior, input.person_mask);

    torch::Tensor rgb = ChannelsLastInput(TensorFromMat(NetworkImage(input.image, net_size)));
    torch::Tensor sparse = ChannelsLastInput(TensorFromMat(ResizeSparseDepth(prior, net_size)));
    cv::Mat pred_small;
    {
      torch::NoGradGuard no_grad;
      pred_small = MatFromTensor(net_->forward(rgb, sparse, /*all_scales=*/false, &depth_thread_)[0]);
    }
    cv::Mat pred;
    cv::resize(pred_small, pred, input.image.size(), 0, 0, cv::INTER_LINEAR);

    // Robust scale check against the metric prior.
    std::vector<float> ratios;
    for (int y = 0; y < prior.rows; ++y) {
      const float* p = prior.ptr<float>(y);
      const float* q = pred.ptr<float>(y);
      for (int x = 0; x < prior.cols; ++x)
        if (p[x] > 0 && q[x] > 0) ratios.push_back(p[x] / q[x]);
    }
    if (int(ratios.size()) >= kMinPriorPixelsForScale) {
      auto mid = ratios.begin() + ratios.size() / 2;
      std::nth_element(ratios.begin(), mid, ratios.end());
      const double scale = *mid;
      if (scale > kMaxScaleDeviation || scale < 1.0 / kMaxScaleDeviation) pred *= scale;
    }
    cv::min(cv::max(pred, options_.min_depth), options_.max_depth, pred);
    if (options_.fuse_max_disagreement > 0) {
      PriorFusionOptions fusion;
      fusion.align_scale = false;  // the scale check above did it
      fusion.influence_radius_px = 3.0;
      fusion.max_relative_disagreement = options_.fuse_max_disagreement;
      const cv::Mat fused = FusePriorWithPrediction(prior, pred, cv::Mat(), fusion).depth;
      fused.copyTo(pred, fused > 0);
    }
    if (paint_people) PaintPeopleAtGroundContact(input, contact, &pred, report);
    return pred;
  }

  CompletionOptions options_;
  fs::path path_;
  NetworkConfig config_;
  CompletionNet net_;
  // The depth encoder's thread (CompletionNetImpl::forward): persistent, so that its
  // OpenMP team and malloc arena stay warm (core/task_threads.h).
  TaskThreads depth_thread_{1};
};

}  // namespace

std::unique_ptr<DepthCompleter> CreateNetworkCompleter(const CompletionOptions& options) {
  return std::make_unique<NetworkCompleter>(options);
}

}  // namespace dnd
