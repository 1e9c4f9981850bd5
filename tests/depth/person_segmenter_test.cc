// The person segmenter (depth/people/person_segmenter.h, depth/network/segmenter_net.h,
// depth/network/train_segmenter.h): model files round-trip and are checked when
// they load, training on a small set of frames with known masks learns them, and
// the shipped model finds the people of a rendered venue it was not trained on.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/depth_io.h"
#include "core/error.h"
#include "datasets/kapture.h"
#include "depth/depth_pipeline.h"
#include "depth/network/segmenter_net.h"
#include "depth/network/train_segmenter.h"
#include "depth/people/person_segmenter.h"
#include "tests/depth/room_scene.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

// A kapture folder of `n` frames: a grey, blocky background with saturated
// upright "figures" (a torso rectangle and a head disc), their instance masks in
// masks/. Saturation is the cue a few training steps can learn.
// With `depth_root`, also a kapture of GT depth there: each figure at the depth
// where a 0.22 m head is as wide as its drawn head (80 px focal), 5 m behind.
void WriteFigureFrames(const fs::path& root, int n, uint64_t seed, cv::Size size = {96, 64},
                       const fs::path& depth_root = {}) {
  std::mt19937_64 rng(seed);
  Kapture kapture;
  KaptureSensor sensor;
  sensor.id = "cam0";
  sensor.camera = Camera::Pinhole(size.width, size.height, 80, 80, size.width / 2.0, size.height / 2.0);
  kapture.sensors[sensor.id] = sensor;
  Kapture depth_kapture;
  depth_kapture.sensors[sensor.id] = sensor;
  KaptureSensor depth_sensor = sensor;
  depth_sensor.id = "cam0_depth";
  depth_sensor.type = "depth";
  depth_kapture.sensors[depth_sensor.id] = depth_sensor;
  fs::create_directories(RecordsDataDir(root));
  for (int i = 0; i < n; ++i) {
    cv::Mat image(size, CV_8UC3), mask(size, CV_16U, cv::Scalar(0));
    cv::Mat depth(size, CV_32F, cv::Scalar(5.f));
    for (int y = 0; y < size.height; y += 8)
      for (int x = 0; x < size.width; x += 8) {
        const int g = 60 + static_cast<int>(rng() % 140);
        image(cv::Rect(x, y, 8, 8) & cv::Rect({}, size)).setTo(cv::Scalar(g, g, g));
      }
    const int figures = 1 + static_cast<int>(rng() % 3);
    for (int f = 1; f <= figures; ++f) {
      const int w = 8 + static_cast<int>(rng() % 10), h = 2 * w + static_cast<int>(rng() % 10);
      const int x = static_cast<int>(rng() % (size.width - w)), y = static_cast<int>(rng() % (size.height - h));
      cv::Scalar colour(rng() % 256, rng() % 256, rng() % 256);
      const int c = static_cast<int>(rng() % 3);
      colour[c] = 255;
      colour[(c + 1) % 3] = 0;
      const cv::Rect torso(x, y + w / 2, w, h - w / 2);
      cv::rectangle(image, torso, colour, cv::FILLED);
      cv::rectangle(mask, torso, cv::Scalar(f), cv::FILLED);
      cv::circle(image, {x + w / 2, y + w / 3}, w / 3, colour, cv::FILLED);
      cv::circle(mask, {x + w / 2, y + w / 3}, w / 3, cv::Scalar(f), cv::FILLED);
      depth.setTo(80.0 * 0.22 / (2 * (w / 3) + 1), mask == f);
    }
    const std::string name = cv::format("frame%03d.png", i);
    cv::imwrite((RecordsDataDir(root) / name).string(), image);
    fs::create_directories(MaskPath(root, name).parent_path());
    cv::imwrite(MaskPath(root, name).string(), mask);
    kapture.records_camera.push_back({i, "cam0", name});
    if (!depth_root.empty()) {
      const std::string depth_name = DepthPathForImage(name);
      fs::create_directories(RecordsDataDir(depth_root));
      WriteKaptureDepth((RecordsDataDir(depth_root) / depth_name).string(), depth);
      depth_kapture.records_camera.push_back({i, "cam0", name});
      depth_kapture.records_depth.push_back({i, "cam0_depth", depth_name});
    }
  }
  WriteKapture(root, kapture);
  if (!depth_root.empty()) WriteKapture(depth_root, depth_kapture);
}

TrainSegmenterOptions TinyOptions(const fs::path& dir) {
  TrainSegmenterOptions o;
  o.inputs = {dir / "train"};
  o.val_images = {dir / "val"};
  o.val_masks = {dir / "val"};
  o.out = dir / "seg.pt";
  o.width = 8;
  o.input_width = 96;
  o.input_height = 64;
  o.crop_width = 64;
  o.crop_height = 48;
  o.batch = 4;
  o.steps = 120;
  o.learning_rate = 3e-3;
  o.threads = 1;
  o.seed = 3;
  return o;
}

TEST(PersonSegmenter, TrainingOnFramesWithMasksLearnsThem) {
  const fs::path dir = test::MakeTempDir("dnd_segmenter_train");
  WriteFigureFrames(dir / "train", 16, 1);
  WriteFigureFrames(dir / "val", 4, 2);
  const TrainSegmenterReport report = TrainSegmenter(TinyOptions(dir));
  EXPECT_EQ(report.steps, 120);
  EXPECT_EQ(report.frames, 16);
  EXPECT_LT(report.last_loss, 0.85 * report.first_loss) << report.Summary();
  ASSERT_EQ(report.val_frames, 4);
  EXPECT_GT(report.val.Iou(), 0.6) << report.Summary();  // held-out frames
  EXPECT_TRUE(fs::exists(dir / "seg.pt.loss.csv"));
  fs::remove_all(dir);
}

// The scale output learns each figure's head width from its mask (the figures'
// sizes vary by 2x), and a model without it starts one with the same person output.
// A person: head disc of radius r hanging at `top`, a neck, then a wider body.
void DrawPerson(cv::Mat* instances, int id, int cx, int top, int r) {
  cv::rectangle(*instances, cv::Rect(cx - r - 2, top + 2 * r + 3, 2 * r + 5, 40), cv::Scalar(id), cv::FILLED);
  cv::rectangle(*instances, cv::Rect(cx - r / 3, top + 2 * r - 1, 2 * (r / 3) + 1, 5), cv::Scalar(id), cv::FILLED);
  cv::circle(*instances, cv::Point(cx, top + r), r, cv::Scalar(id), cv::FILLED);
}

TEST(PersonSegmenter, HeadLabelsKeepNearHeadsThatTouchOthersAndRefuseCutOnes) {
  cv::Mat instances = cv::Mat::zeros(120, 160, CV_16U);
  DrawPerson(&instances, 2, 71, 24, 6);   // behind: the left half of its head is hidden by person 1
  DrawPerson(&instances, 1, 62, 20, 8);   // in front, touching person 2
  DrawPerson(&instances, 3, 130, 0, 7);   // head cut by the top border
  DrawPerson(&instances, 4, 130, 60, 5);  // alone
  cv::Mat log_scale, valid;
  HeadScaleLabels(instances, &log_scale, &valid);
  auto width_of = [&](int id) {
    for (int y = 0; y < instances.rows; ++y)
      for (int x = 0; x < instances.cols; ++x)
        if (instances.at<uint16_t>(y, x) == id)
          return valid.at<float>(y, x) > 0 ? std::exp(log_scale.at<float>(y, x)) * instances.cols : 0.0;
    return -1.0;
  };
  EXPECT_NEAR(width_of(1), 17, 0.5);  // a disc of radius 8 is 17 px wide
  EXPECT_NEAR(width_of(4), 11, 0.5);
  EXPECT_EQ(width_of(2), 0);          // cut at a side: narrower than it is deep
  EXPECT_EQ(width_of(3), 0);
  // Every pixel of a labelled person carries its label, the others none.
  EXPECT_EQ(cv::countNonZero(valid), cv::countNonZero(instances == 1) + cv::countNonZero(instances == 4));
}

// Labels from GT depth: the width a 0.22 m head would have at each person pixel's
// depth, also for a person whose head the top border cuts (no mask-measured label).
TEST(PersonSegmenter, MetricLabelsComeFromDepthOnEveryPersonPixel) {
  cv::Mat instances = cv::Mat::zeros(30, 40, CV_16U);
  cv::rectangle(instances, cv::Rect(5, 0, 10, 30), cv::Scalar(3), cv::FILLED);  // cut by the top border
  cv::Mat depth(30, 40, CV_32F, cv::Scalar(5.f));
  depth(cv::Rect(5, 0, 10, 30)).setTo(2.f);
  depth.at<float>(10, 8) = 0.f;  // no depth there: no label
  cv::Mat log_scale, valid;
  MetricScaleLabels(instances, depth, 100.0, 0.22, &log_scale, &valid);
  EXPECT_EQ(cv::countNonZero(valid), 10 * 30 - 1);
  EXPECT_EQ(valid.at<float>(10, 8), 0.f);
  EXPECT_EQ(valid.at<float>(5, 20), 0.f);  // background
  EXPECT_NEAR(std::exp(log_scale.at<float>(20, 10)) * 40, 100.0 * 0.22 / 2.0, 1e-4);  // 11 px
  cv::Mat head_log_scale, head_valid;
  HeadScaleLabels(instances, &head_log_scale, &head_valid);
  EXPECT_EQ(cv::countNonZero(head_valid), 0);
  EXPECT_THROW(MetricScaleLabels(instances, cv::Mat(30, 41, CV_32F, cv::Scalar(1.f)), 100.0, 0.22, &log_scale, &valid),
               InputError);
}

// The same figures, their scale labelled from GT depth instead of the masks' heads:
// the depth is that of a 0.22 m head as wide as the drawn one, so the held-out
// error (against the mask-measured heads) falls as with the mask labels.
TEST(PersonSegmenter, ScaleOutputLearnsFromMetricDepthLabels) {
  const fs::path dir = test::MakeTempDir("dnd_segmenter_metric");
  WriteFigureFrames(dir / "train", 16, 1, {96, 64}, dir / "train_gt");
  WriteFigureFrames(dir / "val", 4, 2);
  TrainSegmenterOptions o = TinyOptions(dir);
  o.steps = 40;
  TrainSegmenter(o);
  o.init = o.out;
  o.out = dir / "metric.pt";
  o.scale = true;
  o.scale_depth = {dir / "train_gt"};
  o.steps = 150;
  const TrainSegmenterReport report = TrainSegmenter(o);
  EXPECT_GE(report.val_scale_error, 0) << report.Summary();
  EXPECT_LT(report.val_scale_error, std::log(1.45)) << report.Summary();
  // An image without its GT depth is named.
  fs::remove(RecordsDataDir(dir / "train_gt") / DepthPathForImage("frame003.png"));
  o.out = dir / "missing.pt";
  o.steps = 1;
  try {
    TrainSegmenter(o);
    ADD_FAILURE() << "a missing depth file was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("frame003"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(dir / "missing.pt"));
  fs::remove_all(dir);
}

TEST(PersonSegmenter, MetricLabelsNeedTheScaleOutputAndOneFolderPerInput) {
  TrainSegmenterOptions o;
  o.inputs = {"a", "b"};
  o.out = "m.pt";
  o.scale = true;
  o.scale_depth = {"a_gt"};
  std::string why;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_NE(why.find("one --scale-depth folder per --input"), std::string::npos) << why;
  o.scale_depth = {"a_gt", "b_gt"};
  EXPECT_TRUE(o.Check(&why)) << why;
  o.scale = false;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_NE(why.find("--scale"), std::string::npos) << why;
}

TEST(PersonSegmenter, ScaleOutputLearnsHeadWidthsFromTheMasks) {
  const fs::path dir = test::MakeTempDir("dnd_segmenter_scale");
  WriteFigureFrames(dir / "train", 16, 1);
  WriteFigureFrames(dir / "val", 4, 2);
  TrainSegmenterOptions o = TinyOptions(dir);
  o.steps = 40;
  const TrainSegmenterReport plain = TrainSegmenter(o);
  EXPECT_EQ(plain.val_scale_error, -1);

  o.init = o.out;
  o.out = dir / "scale.pt";
  o.scale = true;
  o.steps = 150;
  const TrainSegmenterReport report = TrainSegmenter(o);
  // Median error of the held-out head widths; the 6 % start is off by 1.4-3x
  // (median about 2x), and 150 steps reach about 1.34x.
  EXPECT_GE(report.val_scale_error, 0) << report.Summary();
  EXPECT_LT(report.val_scale_error, std::log(1.45)) << report.Summary();
  PersonSegmenterOptions options;
  options.model_path = o.out.string();
  const auto loaded = PersonSegmenter::Load(options);
  EXPECT_TRUE(loaded->HasHeadWidth());
  const cv::Mat image(64, 96, CV_8UC3, cv::Scalar(30, 120, 200));
  const PersonProbabilities p = loaded->Predict(image);
  ASSERT_EQ(p.head_width.size(), image.size());
  EXPECT_GT(p.head_width.at<float>(5, 5), 0);

  // The copy into a model with the extra output keeps the first two outputs.
  PersonSegmenterNet from = LoadPersonSegmenter(dir / "seg.pt");
  SegmenterConfig config = from->config;
  config.scale_output = true;
  PersonSegmenterNet to(config);
  CopySegmenterWeights(from, to);
  to->eval();
  torch::NoGradGuard no_grad;
  const torch::Tensor rgb = torch::rand({1, 3, 64, 96});
  EXPECT_TRUE(torch::allclose(from->forward(rgb), to->forward(rgb).narrow(1, 0, 2)));
  config.width = 12;
  EXPECT_THROW(CopySegmenterWeights(from, PersonSegmenterNet(config)), InputError);
  fs::remove_all(dir);
}

TEST(PersonSegmenter, ModelRoundTripsAndMismatchesAreRefused) {
  const fs::path dir = test::MakeTempDir("dnd_segmenter_io");
  SegmenterConfig config;
  config.width = 8;
  config.input_width = 64;
  config.input_height = 48;
  torch::manual_seed(5);
  PersonSegmenterNet net(config);
  net->eval();
  SavePersonSegmenter(net, dir / "m.pt", {{"note", "test"}});
  PersonSegmenterOptions options;
  options.model_path = (dir / "m.pt").string();
  const auto loaded = PersonSegmenter::Load(options);
  const cv::Mat image(48, 64, CV_8UC3, cv::Scalar(30, 120, 200));
  EXPECT_FALSE(loaded->HasHeadWidth());
  EXPECT_TRUE(loaded->Predict(image).head_width.empty());
  const cv::Mat p = loaded->Predict(image).person;
  ASSERT_EQ(p.type(), CV_32F);
  ASSERT_EQ(p.size(), image.size());
  {
    torch::NoGradGuard no_grad;
    const torch::Tensor rgb = torch::tensor({200.f / 255, 120.f / 255, 30.f / 255}).view({1, 3, 1, 1}).expand({1, 3, 48, 64});
    const torch::Tensor expected = torch::sigmoid(net->forward(rgb.contiguous()));
    EXPECT_NEAR(p.at<float>(10, 20), expected[0][0][10][20].item<float>(), 1e-5);
  }
  // Another width in the JSON: the weights no longer fit.
  nlohmann::json json = nlohmann::json::parse(ReadTextFile(dir / "m.json"));
  json["width"] = 12;
  WriteTextFile(dir / "m.json", json.dump());
  try {
    PersonSegmenter::Load(options);
    FAIL() << "a JSON of another width must be refused";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("m.pt"), std::string::npos) << e.what();
  }
  json["width"] = 8;
  json["format"] = "dnd-completion-net";
  WriteTextFile(dir / "m.json", json.dump());
  EXPECT_THROW(PersonSegmenter::Load(options), InputError);
  options.model_path = (dir / "absent.pt").string();
  EXPECT_THROW(PersonSegmenter::Load(options), InputError);
  fs::remove_all(dir);
}

TEST(PersonSegmenter, InstancesDropSpeckleAndSplitAtBoundaries) {
  PersonProbabilities p;
  p.person = cv::Mat(40, 60, CV_32F, cv::Scalar(0.1));
  p.boundary = cv::Mat(40, 60, CV_32F, cv::Scalar(0.0));
  p.person(cv::Rect(5, 5, 10, 20)).setTo(0.9);    // person 1: 200 px, alone
  p.person(cv::Rect(30, 10, 20, 25)).setTo(0.7);  // persons 2 and 3 side by side: 500 px
  p.boundary(cv::Rect(39, 10, 2, 25)).setTo(0.8); // ... with a boundary between them
  p.person(cv::Rect(55, 2, 2, 2)).setTo(0.95);    // speckle: 4 px
  PersonSegmenterOptions options;
  options.min_blob_area = 12.0 / (40 * 60);  // the default's 12 px, at this small image's size
  options.grow_pixels = 0;
  const cv::Mat instances = InstancesFromProbabilities(p, options);
  ASSERT_EQ(instances.type(), CV_16U);
  double max_id = 0;
  cv::minMaxLoc(instances, nullptr, &max_id);
  EXPECT_EQ(max_id, 3);
  EXPECT_EQ(cv::countNonZero(instances), 700);  // boundary pixels stay people
  // Grown by a pixel all round: person 1 becomes 12 x 22, the pair 22 x 27; the speckle stays gone.
  options.grow_pixels = 1;
  const cv::Mat grown = InstancesFromProbabilities(p, options);
  EXPECT_EQ(cv::countNonZero(grown), 12 * 22 + 22 * 27);
  EXPECT_EQ(grown.at<uint16_t>(4, 4), instances.at<uint16_t>(5, 5));
  EXPECT_EQ(grown.at<uint16_t>(3, 56), 0);
  options.grow_pixels = 0;
  const uint16_t left = instances.at<uint16_t>(20, 32), right = instances.at<uint16_t>(20, 47);
  EXPECT_NE(left, right);
  EXPECT_EQ(instances.at<uint16_t>(20, 39), left);   // each boundary pixel joins its nearer side
  EXPECT_EQ(instances.at<uint16_t>(20, 40), right);
  EXPECT_NE(instances.at<uint16_t>(10, 10), left);
  EXPECT_EQ(instances.at<uint16_t>(3, 56), 0);
  // Without the boundary channel the pair is one blob.
  p.boundary = cv::Mat();
  cv::minMaxLoc(InstancesFromProbabilities(p, options), nullptr, &max_id);
  EXPECT_EQ(max_id, 2);
}

// Hysteresis: pixels between `threshold` and `seed_threshold` are people only where
// they touch a pixel above the seed threshold (a venue model's weaker torso pixels
// next to its sure head; not a weak blob on its own).
TEST(PersonSegmenter, WeakPixelsCountWhereTheyTouchAStrongOne) {
  PersonProbabilities p;
  p.person = cv::Mat(40, 60, CV_32F, cv::Scalar(0.1));
  p.person(cv::Rect(5, 5, 10, 10)).setTo(0.9);    // a sure core: 100 px
  p.person(cv::Rect(5, 15, 10, 15)).setTo(0.35);  // its weak continuation: 150 px
  p.person(cv::Rect(40, 5, 10, 20)).setTo(0.4);   // a weak blob alone: 200 px
  PersonSegmenterOptions options;
  options.grow_pixels = 0;
  EXPECT_EQ(cv::countNonZero(InstancesFromProbabilities(p, options)), 100);  // 0 = 0.5 without a model
  options.threshold = 0.3;
  const cv::Mat weak = InstancesFromProbabilities(p, options);
  EXPECT_EQ(cv::countNonZero(weak), 250);
  EXPECT_EQ(weak.at<uint16_t>(25, 8), weak.at<uint16_t>(8, 8));  // one person
  EXPECT_EQ(weak.at<uint16_t>(10, 45), 0);
  options.seed_threshold = 0.3;  // plain thresholding
  EXPECT_EQ(cv::countNonZero(InstancesFromProbabilities(p, options)), 450);
  options.seed_threshold = 1.0;
  std::string why;
  EXPECT_FALSE(options.Check(&why));
}

// A model carries the threshold it is to be used at: threshold 0 reads it, an
// explicit one overrides it, a bad one is refused naming the file.
TEST(PersonSegmenter, ModelCarriesItsThreshold) {
  const fs::path dir = test::MakeTempDir("dnd_segmenter_threshold");
  SegmenterConfig config;
  config.width = 8;
  config.input_width = 64;
  config.input_height = 48;
  PersonSegmenterNet net(config);
  net->eval();
  SavePersonSegmenter(net, dir / "plain.pt");
  SavePersonSegmenter(net, dir / "venue.pt", {{"person_threshold", 0.3}});
  SavePersonSegmenter(net, dir / "bad.pt", {{"person_threshold", 1.5}});
  PersonSegmenterOptions options;
  options.model_path = (dir / "plain.pt").string();
  EXPECT_DOUBLE_EQ(PersonSegmenter::Load(options)->options().threshold, kDefaultPersonThreshold);
  options.model_path = (dir / "venue.pt").string();
  EXPECT_DOUBLE_EQ(PersonSegmenter::Load(options)->options().threshold, 0.3);
  options.threshold = 0.6;
  EXPECT_DOUBLE_EQ(PersonSegmenter::Load(options)->options().threshold, 0.6);
  options.threshold = 0;
  options.model_path = (dir / "bad.pt").string();
  try {
    PersonSegmenter::Load(options);
    FAIL() << "a threshold outside (0, 1) must be refused";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.json"), std::string::npos) << e.what();
  }
  fs::remove_all(dir);
}

// Training writes the threshold; the zoom augmentation still learns the figures;
// keeping the whole init share gives back the init model's predictions.
TEST(PersonSegmenter, TrainingWritesItsThresholdZoomsAndKeepsItsInit) {
  const fs::path dir = test::MakeTempDir("dnd_segmenter_zoom");
  WriteFigureFrames(dir / "train", 16, 1);
  WriteFigureFrames(dir / "val", 4, 2);
  TrainSegmenterOptions o = TinyOptions(dir);
  o.max_zoom = 2.0;
  o.person_threshold = 0.4;
  const TrainSegmenterReport zoomed = TrainSegmenter(o);
  EXPECT_GT(zoomed.val.Iou(), 0.35) << zoomed.Summary();  // 0.44: the magnified 96x64 crops are harder to fit in 120 steps
  const nlohmann::json json = nlohmann::json::parse(ReadTextFile(dir / "seg.json"));
  EXPECT_DOUBLE_EQ(json.at("person_threshold").get<double>(), 0.4);

  fs::copy_file(dir / "seg.pt", dir / "init.pt");
  fs::copy_file(dir / "seg.json", dir / "init.json");
  TrainSegmenterOptions again = TinyOptions(dir);
  again.init = dir / "init.pt";
  again.steps = 10;
  again.learning_rate = 1e-2;  // moves the weights far in 10 steps
  again.keep_init_share = 1.0;
  again.val_images.clear();
  again.val_masks.clear();
  TrainSegmenter(again);
  PersonSegmenterOptions load;
  load.model_path = (dir / "init.pt").string();
  const auto init = PersonSegmenter::Load(load);
  load.model_path = (dir / "seg.pt").string();
  const auto kept = PersonSegmenter::Load(load);
  const cv::Mat image = cv::imread((RecordsDataDir(dir / "val") / "frame000.png").string());
  cv::Mat diff;
  cv::absdiff(init->Predict(image).person, kept->Predict(image).person, diff);
  double worst = 0;
  cv::minMaxLoc(diff, nullptr, &worst);
  EXPECT_LT(worst, 1e-4);
  again.keep_init_share = 0.0;
  TrainSegmenter(again);
  const auto moved = PersonSegmenter::Load(load);
  cv::absdiff(init->Predict(image).person, moved->Predict(image).person, diff);
  cv::minMaxLoc(diff, nullptr, &worst);
  EXPECT_GT(worst, 1e-2);  // so the first comparison could fail
  again.keep_init_share = 0.5;
  again.init.clear();
  std::string why;
  EXPECT_FALSE(again.Check(&why));
  fs::remove_all(dir);
}

TEST(PersonSegmenter, LearnedMaskSourceNeedsItsModel) {
  EXPECT_EQ(OccluderMaskSourceFromString("learned"), OccluderMaskSource::kLearned);
  MapBundle map;
  DepthPipelineOptions options;
  options.occluders.source = OccluderMaskSource::kLearned;
  options.segmenter.model_path = "/nonexistent/seg.pt";
  options.completion.method = CompletionMethod::kNearest;
  try {
    DepthPipeline pipeline(map, options);
    FAIL() << "a missing segmenter must be refused";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/seg.pt"), std::string::npos) << e.what();
  }
}

// --second-opinion auto: beside a segmenter other than the shipped one (a venue's
// own; here a copy of the shipped model under another name) the shipped segmenter
// is asked on a frame whose map agrees with the image; beside the shipped one
// itself, or with "none", it is not.
TEST(PersonSegmenter, SecondOpinionAutoAsksTheShippedSegmenterBesideAVenueOne) {
  const fs::path shipped = DefaultSegmenterPath();
  if (!fs::exists(shipped)) GTEST_SKIP() << "no shipped segmenter at " << shipped;
  const fs::path dir = test::MakeTempDir("dnd_second_opinion");
  fs::copy_file(shipped, dir / "venue.pt");
  fs::path json = shipped;
  json.replace_extension(".json");
  fs::copy_file(json, dir / "venue.json");
  const test::Room room = test::MakeRoom(Camera::Pinhole(320, 240, 260, 260, 159.5, 119.5), 6000);
  DepthPipelineOptions options;
  options.occluders.source = OccluderMaskSource::kLearned;
  options.completion.method = CompletionMethod::kNearest;
  auto asked = [&](const std::string& first, const std::string& second) {
    options.segmenter.model_path = first;
    options.second_opinion.model_path = second;
    const DepthFrame frame = DepthPipeline(room.map, options).Run(room.image, room.camera, room.cam_from_world);
    EXPECT_LT(frame.second_opinion.outside_share, 0.1);
    return frame.Summary()["second_opinion"]["asked"].get<bool>();
  };
  EXPECT_TRUE(asked((dir / "venue.pt").string(), "auto"));
  EXPECT_FALSE(asked((dir / "venue.pt").string(), "none"));
  EXPECT_FALSE(asked("", "auto"));
  EXPECT_TRUE(asked("", (dir / "venue.pt").string()));
  options.second_opinion.model_path = "/nonexistent/second.pt";
  EXPECT_THROW(DepthPipeline(room.map, options), InputError);
  fs::remove_all(dir);
}

// The shipped model on a rendered venue (seed 7: the demo's; the model was trained
// on seeds >= 100) against the GT person masks of its query frames.
TEST(PersonSegmenter, ShippedModelFindsThePeopleOfAnUnseenVenue) {
  const fs::path model = DefaultSegmenterPath();
  if (!fs::exists(model)) GTEST_SKIP() << "no shipped segmenter at " << model;
  const test::DndWorld world =
      test::CachedDndWorld("e2e_tiny7", "--preset tiny --seed 7 --threads 2", "--threads 2");
  DND_REQUIRE_WORLD(world);
  const auto segmenter = PersonSegmenter::Load({});
  int64_t frames = 0;
  const MaskOverlap overlap = ScoreSegmenter(*segmenter, world.dataset / "query", world.dataset / "query_gt", &frames);
  EXPECT_EQ(frames, 15);
  EXPECT_GT(overlap.Iou(), 0.6) << "precision " << overlap.Precision() << " recall " << overlap.Recall();
}

// Real frames, where the segmenter trained on synthetic venues generalises poorly
// (docs/training.md): two walking people of TUM fr3 (Mask R-CNN mask; IoU 0.29),
// and the people-free TUM fr1 office, where 29 % of the pixels come out as people
// (false people remove map points and get painted at the floor; the ground-contact
// refutation catches the largest). The bounds guard against regressions.
TEST(PersonSegmenter, ShippedModelOnRealFrames) {
  const fs::path data = test::SharedDataDir();
  DND_REQUIRE_SHARED_DATA(data);
  const fs::path model = DefaultSegmenterPath();
  if (!fs::exists(model)) GTEST_SKIP() << "no shipped segmenter at " << model;
  const auto segmenter = PersonSegmenter::Load({});
  const fs::path walking = data / "tum_fr3_walking_frame";
  if (fs::is_directory(walking)) {
    auto first = [](const fs::path& dir) { return fs::directory_iterator(dir)->path(); };
    const cv::Mat image = ReadImage(first(walking / "rgb").string());
    const cv::Mat person = cv::imread(first(walking / "mask").string(), cv::IMREAD_GRAYSCALE) == 0;
    MaskOverlap overlap;
    overlap.Add(segmenter->Instances(image), person);
    RecordProperty("walking_iou", std::to_string(overlap.Iou()));
    EXPECT_GT(overlap.Iou(), 0.2) << "precision " << overlap.Precision() << " recall " << overlap.Recall();
  }
  const fs::path office = data / "tum_fr1_rpy_dev" / "rgb";
  if (fs::is_directory(office)) {
    std::vector<fs::path> frames;
    for (const auto& entry : fs::directory_iterator(office)) frames.push_back(entry.path());
    std::sort(frames.begin(), frames.end());
    int64_t person = 0, total = 0;
    for (size_t i = 0; i < frames.size(); i += 12) {
      const cv::Mat image = ReadImage(frames[i].string());
      person += cv::countNonZero(segmenter->Instances(image));
      total += image.total();
    }
    RecordProperty("office_person_fraction", std::to_string(double(person) / total));
    EXPECT_LT(double(person) / total, 0.35);
  }
}

}  // namespace
}  // namespace dnd
