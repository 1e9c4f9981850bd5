#include <opencv2/core.hpp>
#include <tbb/global_control.h>

#include <memory>
#include <thread>

#include "tools/commands.h"

namespace dnd {

void AddNotImplementedCommand(CLI::App& app, const std::string& name, const std::string& help) {
  CLI::App* sub = app.add_subcommand(name, help + " [not implemented yet]");
  sub->allow_extras();
  sub->callback([name] {
    throw NotImplemented("'" + name + "' is not implemented yet in this build");
  });
}

void ApplyThreads(int threads) {
  static std::unique_ptr<tbb::global_control> control;
  const int n = threads > 0 ? threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  control = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, n);
  cv::setNumThreads(n);
}

}  // namespace dnd
