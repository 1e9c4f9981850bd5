#include "query/eval_depth.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "core/depth_io.h"
#include "core/error.h"
#include "datasets/kapture.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

constexpr int kW = 40, kH = 30;

cv::Mat GtDepth(int k) {
  cv::Mat d(kH, kW, CV_32FC1);
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) d.at<float>(y, x) = 0.5f + 0.1f * x + 0.05f * y + 0.3f * k;
  d.at<float>(0, 0) = 0.f;   // invalid GT
  d.at<float>(1, 0) = 50.f;  // beyond max depth
  return d;
}

// Writes a GT kapture (query_gt-like) with n frames; masks on frame 1 when asked.
fs::path WriteGt(int n, bool masks) {
  const auto root = test::MakeTempDir("eval_gt");
  Kapture k;
  const Camera cam = Camera::Pinhole(kW, kH, 30, 30, 19.5, 14.5);
  k.sensors["cam0"] = {"cam0", "", "camera", cam};
  k.sensors["cam0_depth"] = {"cam0_depth", "", "depth", cam};
  for (int i = 0; i < n; ++i) {
    const std::string image = "rgb/" + std::to_string(1000 + i) + ".jpg";
    k.records_camera.push_back({1000 + i, "cam0", image});
    k.records_depth.push_back({1000 + i, "cam0_depth", DepthPathForImage(image)});
    k.trajectories[{1000 + i, "cam0"}] = Rigid3d();
    WriteKaptureDepth(RecordPath(root, k.records_depth.back()).string(), GtDepth(i));
    if (masks && i == 1) {
      cv::Mat mask(kH, kW, CV_16UC1, cv::Scalar(0));
      mask(cv::Rect(10, 10, 5, 4)) = 1;  // 20 person pixels
      WriteMask16(MaskPath(root, image).string(), mask);
    }
  }
  WriteKapture(root, k);
  return root;
}

// Writes predictions = factor * GT, in reverse order, with a sensors.txt when asked.
fs::path WritePred(int n, double factor, bool with_sensors, int skip = -1) {
  const auto root = test::MakeTempDir("eval_pred");
  Kapture k;
  const Camera cam = Camera::Pinhole(kW, kH, 30, 30, 19.5, 14.5);
  k.sensors["cam0_depth"] = {"cam0_depth", "", "depth", cam};
  for (int i = n - 1; i >= 0; --i) {
    if (i == skip) continue;
    const std::string path = DepthPathForImage("rgb/" + std::to_string(1000 + i) + ".jpg");
    k.records_depth.push_back({5 + i, "cam0_depth", path});  // timestamps deliberately differ
    cv::Mat d = GtDepth(i) * factor;
    d.at<float>(0, 0) = 3.f;  // prediction where GT is invalid: ignored
    WriteKaptureDepth(RecordPath(root, k.records_depth.back()).string(), d);
  }
  WriteKapture(root, k);
  if (!with_sensors) fs::remove(root / "sensors" / "sensors.txt");
  return root;
}

TEST(EvalDepth, GroundTruthAgainstItselfHasZeroError) {
  const auto gt = WriteGt(3, false);
  const auto pred = WritePred(3, 1.0, true);
  const DepthEvalResult r = EvaluateDepth(gt, pred, {});
  EXPECT_EQ(r.frames, 3);
  EXPECT_EQ(r.frames_missing, 0);
  EXPECT_EQ(r.fb.pixels, 3 * (kW * kH - 2));
  EXPECT_DOUBLE_EQ(r.fb.coverage, 1.0);
  EXPECT_EQ(r.fb.abs_rel, 0.0);
  EXPECT_EQ(r.fb.sq_rel, 0.0);
  EXPECT_EQ(r.fb.rmse, 0.0);
  EXPECT_EQ(r.fb.rmse_log, 0.0);
  EXPECT_EQ(r.fb.d1, 1.0);
  EXPECT_EQ(r.fb.d3, 1.0);
  // No masks: F is empty with pixels 0, metrics null in the JSON.
  EXPECT_EQ(r.f.pixels, 0);
  const auto j = r.ToJson();
  EXPECT_EQ(j["frames"], 3);
  EXPECT_EQ(j["F"]["pixels"], 0);
  EXPECT_TRUE(j["F"]["abs_rel"].is_null());
  for (const char* key : {"abs_rel", "sq_rel", "rmse", "rmse_log", "d1", "d2", "d3", "pixels", "coverage"}) {
    EXPECT_TRUE(j["F+B"].contains(key)) << key;
    EXPECT_TRUE(j["F"].contains(key)) << key;
  }
}

TEST(EvalDepth, ScaledPredictionGivesKnownAbsRelAndRmseLog) {
  const auto gt = WriteGt(2, true);
  const auto pred = WritePred(2, 1.1, false);  // sizes from GT
  const DepthEvalResult r = EvaluateDepth(gt, pred, {});
  EXPECT_NEAR(r.fb.abs_rel, 0.1, 1e-6);
  EXPECT_NEAR(r.fb.rmse_log, std::log(1.1), 1e-6);
  EXPECT_EQ(r.fb.d1, 1.0);
  // F: the 20 masked pixels of frame 1, same ratio.
  EXPECT_EQ(r.f.pixels, 20);
  EXPECT_NEAR(r.f.abs_rel, 0.1, 1e-6);
  EXPECT_NEAR(r.f.rmse_log, std::log(1.1), 1e-6);
  EXPECT_DOUBLE_EQ(r.f.coverage, 1.0);
  // B: everything outside the masks; 10 % too far is never 25 % too near.
  EXPECT_EQ(r.b.pixels + r.f.pixels, r.fb.pixels);
  EXPECT_NEAR(r.b.abs_rel, 0.1, 1e-6);
  EXPECT_EQ(r.fb.near_25, 0.0);
  const DepthEvalResult near = EvaluateDepth(gt, WritePred(2, 0.7, false), {});
  EXPECT_EQ(near.b.near_25, 1.0);  // 30 % nearer everywhere: every pixel a ghost
  EXPECT_EQ(near.ToJson()["B"]["near_25"], 1.0);
  // sq_rel = mean(0.01 gt), rmse = 0.1 * sqrt(mean(gt^2)) over the valid pixels.
  double sum = 0, sum_sq = 0;
  int64_t n = 0;
  for (int i = 0; i < 2; ++i) {
    const cv::Mat g = GtDepth(i);
    for (int y = 0; y < kH; ++y)
      for (int x = 0; x < kW; ++x) {
        const double v = g.at<float>(y, x);
        if (v < 0.1 || v > 10) continue;
        sum += v;
        sum_sq += v * v;
        ++n;
      }
  }
  EXPECT_EQ(r.fb.pixels, n);
  EXPECT_NEAR(r.fb.sq_rel, 0.01 * sum / n, 1e-6);
  EXPECT_NEAR(r.fb.rmse, 0.1 * std::sqrt(sum_sq / n), 1e-5);
  // Median scaling removes a global scale error.
  DepthEvalOptions options;
  options.median_scale = true;
  const DepthEvalResult s = EvaluateDepth(gt, pred, options);
  EXPECT_NEAR(s.fb.abs_rel, 0.0, 1e-6);
  EXPECT_NEAR(s.rows[0].scale, 1 / 1.1, 1e-6);
  EXPECT_TRUE(s.ToJson()["median_scale"].get<bool>());
}

TEST(EvalDepth, PoolsPixelsAndCountsMissingFramesInCoverage) {
  const auto gt = WriteGt(3, false);
  const auto pred = WritePred(3, 1.0, true, /*skip=*/1);
  const DepthEvalResult r = EvaluateDepth(gt, pred, {});
  EXPECT_EQ(r.frames, 3);
  EXPECT_EQ(r.frames_missing, 1);
  EXPECT_NEAR(r.fb.coverage, 2.0 / 3.0, 1e-12);
  ASSERT_EQ(r.rows.size(), 3u);
  EXPECT_FALSE(r.rows[1].has_prediction);
  EXPECT_EQ(r.rows[1].image, "rgb/1001.jpg");
  // Pixel-pooled, not a mean of frame means: one frame with a large error on few
  // pixels weighs by its pixels.
  DepthEvaluator ev({});
  cv::Mat gt1(1, 1, CV_32FC1, cv::Scalar(1.f)), pred1(1, 1, CV_32FC1, cv::Scalar(2.f));
  cv::Mat gt9(1, 9, CV_32FC1, cv::Scalar(1.f)), pred9 = gt9.clone();
  ev.AddFrame("a", gt1, pred1, cv::Mat());
  ev.AddFrame("b", gt9, pred9, cv::Mat());
  EXPECT_NEAR(ev.Result().fb.abs_rel, 0.1, 1e-12);  // 1/10, not (1 + 0)/2
  // CSV: header + one row per frame.
  const std::string csv = r.ToCsv();
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 4);
}

// GT and prediction kaptures whose frame k is `images[k]` (its depth GtDepth(k));
// the prediction holds the frames in `predicted`, each at `pred_paths[k]`.
std::pair<fs::path, fs::path> WriteRuns(const std::vector<std::string>& images, const std::vector<int>& predicted,
                                        const std::vector<std::string>& pred_paths) {
  const auto gt_root = test::MakeTempDir("eval_gt_runs"), pred_root = test::MakeTempDir("eval_pred_runs");
  const Camera cam = Camera::Pinhole(kW, kH, 30, 30, 19.5, 14.5);
  Kapture gt, pred;
  gt.sensors["cam0"] = {"cam0", "", "camera", cam};
  gt.sensors["cam0_depth"] = pred.sensors["cam0_depth"] = {"cam0_depth", "", "depth", cam};
  for (size_t k = 0; k < images.size(); ++k) {
    const int64_t t = 1000 + static_cast<int64_t>(k);
    gt.records_camera.push_back({t, "cam0", images[k]});
    gt.records_depth.push_back({t, "cam0_depth", DepthPathForImage(images[k])});
    WriteKaptureDepth(RecordPath(gt_root, gt.records_depth.back()).string(), GtDepth(static_cast<int>(k)));
  }
  for (const int k : predicted) {
    pred.records_depth.push_back({1000 + k, "cam0_depth", pred_paths[k]});
    WriteKaptureDepth(RecordPath(pred_root, pred.records_depth.back()).string(), GtDepth(k));
  }
  WriteKapture(gt_root, gt);
  WriteKapture(pred_root, pred);
  return {gt_root, pred_root};
}

TEST(EvalDepth, AFrameWithoutItsPredictionIsMissingWhereAnotherRunSharesItsName) {
  // Two runs repeat the name 000004; only the second run's frame was predicted.
  const std::vector<std::string> images = {"q00/000004.png", "q01/000004.png"};
  const auto [gt, pred] = WriteRuns(images, {1}, {"q00/000004.depth", "q01/000004.depth"});
  const DepthEvalResult r = EvaluateDepth(gt, pred, {});
  ASSERT_EQ(r.rows.size(), 2u);
  EXPECT_FALSE(r.rows[0].has_prediction) << "q00/000004 took q01/000004's depth";
  EXPECT_TRUE(r.rows[1].has_prediction);
  EXPECT_EQ(r.frames_missing, 1);
  EXPECT_NEAR(r.fb.abs_rel, 0.0, 1e-6);
  // Where the name is the GT's only one, a prediction filed under another folder is still found by it.
  const auto [gt1, pred1] = WriteRuns({"rgb/000007.png"}, {0}, {"flat/000007.depth"});
  const DepthEvalResult one = EvaluateDepth(gt1, pred1, {});
  ASSERT_EQ(one.rows.size(), 1u);
  EXPECT_TRUE(one.rows[0].has_prediction);
}

TEST(EvalDepth, DepthRangeAndInvalidPredictionsAreExcluded) {
  DepthEvaluator ev({});
  cv::Mat gt = (cv::Mat_<float>(1, 5) << 0.05f, 1.f, 2.f, 11.f, 3.f);
  cv::Mat pred = (cv::Mat_<float>(1, 5) << 1.f, 1.f, 0.f, 11.f, std::nanf(""));
  ev.AddFrame("x", gt, pred, cv::Mat());
  const DepthMetrics m = ev.Result().fb;
  EXPECT_EQ(m.valid_gt_pixels, 3);  // 1, 2, 3 m
  EXPECT_EQ(m.pixels, 1);           // only 1 m has a valid prediction
  EXPECT_NEAR(m.coverage, 1.0 / 3.0, 1e-12);
}

TEST(EvalDepth, WrongSizedPredictionFileNamesIt) {
  const auto gt = WriteGt(1, false);
  const auto pred = WritePred(1, 1.0, false);
  const auto file = pred / "sensors" / "records_data" / "rgb" / "1000.depth";
  fs::resize_file(file, 100);
  try {
    EvaluateDepth(gt, pred, {});
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("1000.depth"), std::string::npos) << e.what();
  }
  EXPECT_THROW(EvaluateDepth(gt, pred / "absent", {}), InputError);
  DepthEvalOptions bad;
  bad.max_depth = 0.05;
  std::string why;
  EXPECT_FALSE(bad.Check(&why));
  EXPECT_THROW(EvaluateDepth(gt, pred, bad), InputError);
}

}  // namespace
}  // namespace dnd
