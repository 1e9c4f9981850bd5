// The learned PersonSegmenter: libtorch stays inside depth/network/.
#include <mutex>

#include <opencv2/imgproc.hpp>
#include <torch/torch.h>

#include "core/error.h"
#include "depth/network/model_io.h"
#include "depth/network/network_input.h"
#include "depth/network/segmenter_net.h"
#include "depth/network/tensor_convert.h"
#include "depth/people/person_segmenter.h"

namespace dnd {
namespace {

class NetworkPersonSegmenter final : public PersonSegmenter {
 public:
  NetworkPersonSegmenter(const PersonSegmenterOptions& options, const fs::path& path)
      : net_(LoadPersonSegmenter(path)) {
    ToChannelsLast(*net_);
    options_ = options;
    if (options_.threshold == 0) {
      const nlohmann::json json = ReadModelJson(path);
      const auto it = json.find("person_threshold");
      options_.threshold = it != json.end() && it->is_number() ? it->get<double>() : kDefaultPersonThreshold;
      if (!(options_.threshold > 0 && options_.threshold < 1))
        throw InputError(ModelJsonPath(path).string(), 0, "person_threshold must be in (0, 1)");
    }
    model_path_ = path;
  }

  PersonProbabilities Predict(const cv::Mat& bgr) const override {
    if (bgr.empty() || bgr.type() != CV_8UC3) throw InputError("person segmenter needs an 8-bit BGR image");
    const SegmenterConfig& config = net_->config;
    const cv::Mat rgb = NetworkImage(bgr, cv::Size(config.input_width, config.input_height));
    torch::Tensor output;
    {
      // BatchNorm in eval mode reads its statistics only, but libtorch does not
      // promise re-entrant modules: one forward at a time.
      std::lock_guard<std::mutex> lock(mutex_);
      torch::NoGradGuard no_grad;
      output = net_->forward(ChannelsLastInput(TensorFromMat(rgb)));
    }
    const torch::Tensor probability = torch::sigmoid(output.narrow(1, 0, 2));
    PersonProbabilities out{MatFromTensor(probability.select(1, 0)), MatFromTensor(probability.select(1, 1)), {}};
    if (config.scale_output) out.head_width = MatFromTensor(torch::exp(output.select(1, 2)) * bgr.cols);
    for (cv::Mat* m : {&out.person, &out.boundary, &out.head_width})
      if (!m->empty() && m->size() != bgr.size()) cv::resize(*m, *m, bgr.size(), 0, 0, cv::INTER_LINEAR);
    return out;
  }
  bool HasHeadWidth() const override { return net_->config.scale_output; }

 private:
  mutable PersonSegmenterNet net_;
  mutable std::mutex mutex_;
};

}  // namespace

fs::path DefaultSegmenterPath() { return ShippedModelPath("person_segmenter.pt", "DND_SEGMENTER"); }

std::string VenueSegmenterPath(const fs::path& map_dir) {
  const fs::path path = map_dir / kVenueSegmenterFile;
  return fs::is_regular_file(path) ? path.string() : std::string();
}

std::unique_ptr<PersonSegmenter> PersonSegmenter::Load(const PersonSegmenterOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("person segmenter options: " + why);
  const fs::path path = options.model_path.empty() ? DefaultSegmenterPath() : fs::path(options.model_path);
  return std::make_unique<NetworkPersonSegmenter>(options, path);
}

}  // namespace dnd
