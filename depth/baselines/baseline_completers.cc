#include "depth/baselines/baseline_completers.h"

#include "core/error.h"
#include "depth/baselines/ip_basic.h"
#include "depth/baselines/joint_bilateral_fill.h"
#include "depth/baselines/nearest_fill.h"
#include "depth/people/ground_contact.h"

namespace dnd {
namespace {

void CheckInput(const CompletionInput& input, bool needs_image) {
  if (input.sparse_depth.type() != CV_32FC1)
    throw InputError("completion input: sparse_depth must be CV_32FC1");
  if (needs_image && (input.image.type() != CV_8UC3 || input.image.size() != input.sparse_depth.size()))
    throw InputError("completion input: image must be CV_8UC3 of the sparse depth's size");
}

class PriorCompleter : public DepthCompleter {
 public:
  cv::Mat Run(const CompletionInput& input, std::vector<PersonDepth>* people) override {
    CheckInput(input, false);
    return input.sparse_depth.clone();
  }
  std::string Name() const override { return "prior"; }
};

class NearestCompleter : public DepthCompleter {
 public:
  cv::Mat Run(const CompletionInput& input, std::vector<PersonDepth>* people) override {
    CheckInput(input, false);
    return NearestFill(input.sparse_depth);
  }
  std::string Name() const override { return "nearest"; }
};

class IpBasicCompleter : public DepthCompleter {
 public:
  explicit IpBasicCompleter(const IpBasicOptions& options) : options_(options) {}
  cv::Mat Run(const CompletionInput& input, std::vector<PersonDepth>* people) override {
    CheckInput(input, false);
    return IpBasicComplete(input.sparse_depth, options_);
  }
  std::string Name() const override { return "ipbasic"; }

 private:
  IpBasicOptions options_;
};

class BilateralCompleter : public DepthCompleter {
 public:
  cv::Mat Run(const CompletionInput& input, std::vector<PersonDepth>* people) override {
    CheckInput(input, true);
    return JointBilateralFill(input.sparse_depth, input.image, options_);
  }
  std::string Name() const override { return "bilateral"; }

 private:
  JointBilateralOptions options_;
};

class GroundContactCompleter : public DepthCompleter {
 public:
  explicit GroundContactCompleter(const GroundContactOptions& options) : options_(options) {}
  cv::Mat Run(const CompletionInput& input, std::vector<PersonDepth>* people) override {
    CheckInput(input, false);
    GroundContactReport report;
    cv::Mat dense = GroundContactComplete(input, options_, &report);
    if (people) *people = PersonDepths(report);
    return dense;
  }
  std::string Name() const override { return "ground-contact"; }

 private:
  GroundContactOptions options_;
};

}  // namespace

std::unique_ptr<DepthCompleter> CreateBaselineCompleter(const CompletionOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("CompletionOptions: " + why);
  IpBasicOptions ip_basic;
  ip_basic.max_depth = options.max_depth;
  switch (options.method) {
    case CompletionMethod::kPrior: return std::make_unique<PriorCompleter>();
    case CompletionMethod::kNearest: return std::make_unique<NearestCompleter>();
    case CompletionMethod::kIpBasic: return std::make_unique<IpBasicCompleter>(ip_basic);
    case CompletionMethod::kBilateral: return std::make_unique<BilateralCompleter>();
    case CompletionMethod::kGroundContact: {
      GroundContactOptions ground;
      ground.background = ip_basic;
      ground.people = options.people;
      ground.min_depth = options.min_depth;
      ground.max_depth = options.max_depth;
      return std::make_unique<GroundContactCompleter>(ground);
    }
    case CompletionMethod::kNetwork: break;
  }
  throw InputError("CreateBaselineCompleter: '" + CompletionMethodToString(options.method) +
                   "' is not a classical baseline");
}

}  // namespace dnd
