// Training on a rendered venue (depth/network/train_data.h and `dnd train`): the
// samples carry the map's floor in the camera, the training prior is filtered as
// at query time, and a few steps on one tiny recording make the loss fall.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <vector>

#include "depth/network/train_data.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

namespace fs = std::filesystem;

// One tiny venue with a single 4-frame training sequence (2 samples) and its map.
class TrainVenue : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(test::MakeTempDir("dnd_train_venue"));
    const std::string dnd = test::DndBinary().string();
    std::string log;
    ASSERT_EQ(test::RunCommand(dnd + " synth --preset tiny --seed 3 --train-sequences 1 --train-frames 4 --threads 1"
                                     " --out " + (*dir_ / "ds").string(), &log), 0) << log;
    ASSERT_EQ(test::RunCommand(dnd + " map --input " + (*dir_ / "ds/mapping").string() + " --out " +
                                   (*dir_ / "map").string() + " --threads 1", &log), 0) << log;
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
  }
  static TrainDataOptions Options() {
    TrainDataOptions o;
    o.inputs = {*dir_ / "ds/train"};
    o.maps = {*dir_ / "map"};
    return o;
  }
  static fs::path* dir_;
};
fs::path* TrainVenue::dir_ = nullptr;

TEST_F(TrainVenue, SamplesCarryTheMapFloorInTheCamera) {
  const TrainDataset dataset(Options());
  ASSERT_EQ(dataset.size(), 2u);
  const TrainSample sample = dataset.Sample(0);
  ASSERT_TRUE(sample.floor_in_cam.has_value());
  // The synthetic floor is z = 0 and up is +z: in the camera the plane's normal is
  // the rotated up axis and its offset is the camera's height above the floor.
  const Rigid3d& cam_from_world = sample.target->cam_from_world;
  const Eigen::Vector3d centre = cam_from_world.Inverse().translation;
  const Eigen::Vector3d up_cam = cam_from_world.RotationMatrix() * Eigen::Vector3d::UnitZ();
  EXPECT_LT((sample.floor_in_cam->head<3>() - up_cam).norm(), 1e-3);
  EXPECT_NEAR((*sample.floor_in_cam)[3], centre.z(), 0.02);  // the map's floor fit, within 2 cm
  EXPECT_GT(centre.z(), 1.0);
}

TEST_F(TrainVenue, AppearancePriorKeepsWhatTheMasksWouldRemove) {
  // People in the training frames: the GT masks remove every prior point on them,
  // the query-time appearance filter misses some; both keep most of the background.
  TrainDataOptions gt = Options(), appearance = Options();
  gt.prior_occluders.source = OccluderMaskSource::kGt;
  appearance.prior_occluders.source = OccluderMaskSource::kAppearance;
  const TrainSample a = TrainDataset(appearance).Sample(0), g = TrainDataset(gt).Sample(0);
  const cv::Mat person = a.target->ids > 0;
  ASSERT_GT(cv::countNonZero(person), 100);
  EXPECT_EQ(cv::countNonZero((g.target->sparse > 0) & person), 0);
  const int on_people = cv::countNonZero((a.target->sparse > 0) & person);
  const int gt_points = cv::countNonZero(g.target->sparse > 0);
  const int appearance_points = cv::countNonZero(a.target->sparse > 0);
  EXPECT_GT(appearance_points, gt_points / 2);
  EXPECT_LT(appearance_points - on_people, gt_points * 3 / 2);
}

std::vector<double> TotalLosses(const fs::path& csv) {
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);  // header: step,lr,total,...
  std::vector<double> totals;
  while (std::getline(in, line)) {
    std::stringstream fields(line);
    std::string step, lr, total;
    std::getline(fields, step, ',');
    std::getline(fields, lr, ',');
    std::getline(fields, total, ',');
    totals.push_back(std::stod(total));
  }
  return totals;
}

TEST_F(TrainVenue, FewStepsOnOneRecordingLowerTheLoss) {
  const fs::path out = *dir_ / "model" / "m.pt";
  std::string log;
  // Batch 2 = the whole recording: every step sees the same frames, so the loss
  // of a working optimiser must fall.
  ASSERT_EQ(test::RunCommand(test::DndBinary().string() + " train --map " + (*dir_ / "map").string() + " --input " +
                                 (*dir_ / "ds/train").string() + " --out " + out.string() +
                                 " --steps 8 --batch 2 --lr 1e-3 --w-depth 0.1 --w-nsc 0.1 --scales 2"
                                 " --threads 1 --checkpoint-every 100",
                             &log),
            0)
      << log;
  EXPECT_TRUE(fs::exists(out));
  EXPECT_TRUE(fs::exists(fs::path(out.string()).replace_extension(".json")));
  const std::vector<double> totals = TotalLosses(out.string() + ".loss.csv");
  ASSERT_EQ(totals.size(), 8u);
  const double first = (totals[0] + totals[1]) / 2, last = (totals[6] + totals[7]) / 2;
  EXPECT_LT(last, 0.9 * first) << "first " << first << ", last " << last;
}

TEST_F(TrainVenue, InitStartsFromAModelsWeights) {
  // Fine-tuning: from a model that has learned this recording, the first loss is
  // already that model's last, well below a fresh start's.
  const fs::path base = *dir_ / "init" / "base.pt", tuned = *dir_ / "init" / "tuned.pt";
  const std::string train = test::DndBinary().string() + " train --map " + (*dir_ / "map").string() + " --input " +
                            (*dir_ / "ds/train").string() +
                            " --batch 2 --w-depth 0.1 --w-nsc 0.1 --scales 2 --threads 1 --checkpoint-every 100";
  std::string log;
  ASSERT_EQ(test::RunCommand(train + " --steps 8 --lr 1e-3 --out " + base.string(), &log), 0) << log;
  ASSERT_EQ(test::RunCommand(train + " --steps 1 --lr 1e-6 --init " + base.string() + " --out " + tuned.string(), &log),
            0)
      << log;
  const std::vector<double> fresh = TotalLosses(base.string() + ".loss.csv");
  const std::vector<double> from_init = TotalLosses(tuned.string() + ".loss.csv");
  ASSERT_EQ(from_init.size(), 1u);
  EXPECT_LT(from_init[0], 0.9 * fresh[0]) << "fresh " << fresh[0] << ", from --init " << from_init[0];
  // Another architecture is refused, naming the model.
  EXPECT_NE(test::RunCommand(train + " --steps 1 --size base --init " + base.string() + " --out " +
                                 (*dir_ / "init" / "bad.pt").string(),
                             &log),
            0);
  EXPECT_NE(log.find("another architecture"), std::string::npos) << log;
}

}  // namespace
}  // namespace dnd
