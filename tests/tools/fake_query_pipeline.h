#pragma once
// A query pipeline without a map, for the server's hostile-input tests, its
// malformed-request battery and the request fuzz target: one 64x48 camera "cam0",
// every well-sized image registered, no depth. `calls` counts the queries that
// reached it (requests refused before the pipeline never do).
#include <atomic>
#include <map>
#include <string>

#include "core/error.h"
#include "query/query_pipeline.h"

namespace dnd::test {

class RegisteringFakePipeline : public QueryPipeline {
 public:
  QueryResult Query(const cv::Mat& image, const Camera& camera, bool) const override {
    if (image.cols != camera.width || image.rows != camera.height) throw InputError("size");
    ++calls;
    QueryResult r;
    r.localization.registered = true;
    return r;
  }
  QueryResult DepthAtPose(const cv::Mat& image, const Camera& camera, const Rigid3d&, const cv::Mat&, int,
                          uint64_t) const override {
    return Query(image, camera, false);
  }
  std::map<std::string, Camera> Cameras() const override {
    return {{"cam0", Camera::Pinhole(64, 48, 50, 50, 31.5, 23.5)}};
  }
  nlohmann::json Describe() const override { return {{"method", "fake"}}; }
  mutable std::atomic<int> calls{0};
};

}  // namespace dnd::test
