#pragma once
// The steps of PaintPeopleAtGroundContact (depth/people/ground_contact.h): each
// person instance is measured (its contact, whether its feet are hidden), then
// given an anchor and painted. People whose feet are visible go first, so that
// those standing behind them are bounded by their depth.
#include <map>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/plane3d.h"
#include "depth/people/ground_contact.h"

namespace dnd {

// One instance's pixels in raster order, with their bounds.
struct InstancePixels {
  std::vector<cv::Point> points;
  int min_y = 0, max_y = -1, min_x = 0, max_x = -1;
  cv::Rect Box() const { return {min_x, min_y, max_x - min_x + 1, max_y - min_y + 1}; }
};
// Per label > 0 of `labels` (CV_32S), its pixels.
std::map<int, InstancePixels> CollectInstances(const cv::Mat& labels);

class PeoplePainter {
 public:
  // `labels`: InstanceLabels(input.person_mask); `plane_in_cam`: the floor. All
  // references must outlive the painter; `dense` (CV_32F, the prior's size) is
  // painted in place. Throws InputError on inconsistent head widths or occluded depth.
  PeoplePainter(const CompletionInput& input, const GroundContactOptions& options, const cv::Mat& labels,
                const Plane3d& plane_in_cam, cv::Mat* dense);
  // Paints every instance (visible feet first) and appends one report per instance.
  void PaintAll(const std::map<int, InstancePixels>& instances, std::vector<PersonContact>* people);

 private:
  // The segmenter's scale of an instance: the median of its learned head widths (0
  // when fewer than half its pixels have one) and, for the spread rule, the
  // 10th-90th percentile spread of their logs.
  struct LearnedScale {
    double median_width = 0, log_spread = 0;
  };
  // What the mask says about one instance before it is placed.
  struct Measurement {
    PersonContact contact;
    std::vector<int> row_width;                     // per row from min_y, the longest run of its pixels
    Eigen::Vector3d ray = Eigen::Vector3d::Zero();  // through the contact pixel
    double ray_floor_t = -1;                        // where that ray meets the floor (-1: it does not)
    double occluder_depth = 0;                      // the deepest painted person right below it (0: none)
    bool feet_hidden = false;
  };

  Measurement Measure(int label, const InstancePixels& pixels) const;
  // The head-fragment rule (PersonHeadOptions::contact_scale_check): visible feet
  // that the learned scale puts far in front of their contact are no feet.
  void CheckContactAgainstLearnedScale(int label, const InstancePixels& pixels, Measurement* m);
  // Places one measured instance: fills m->contact's depth and source and paints it.
  void Place(int label, const InstancePixels& pixels, Measurement* m);
  // Hidden feet with learned head widths; false when the instance has too few.
  bool PlaceByLearnedHead(int label, const InstancePixels& pixels, Measurement* m);
  // Hidden feet without learned widths: the measured head, else the contact as an
  // upper bound; the anchor, or nullopt-like zero with the source left kBackground.
  Eigen::Vector3d AnchorFromMeasuredHead(const InstancePixels& pixels, Measurement* m) const;
  // A vertical billboard through `anchor` (camera coordinates) facing the camera;
  // false when the anchor is out of the depth range.
  bool PaintBillboard(const InstancePixels& pixels, const Eigen::Vector3d& anchor);
  // The map the instance hides lies in front of depth z.
  bool Refuted(const InstancePixels& pixels, double z) const;
  const LearnedScale& ScaleOf(int label, const InstancePixels& pixels);

  const CompletionInput& input_;
  const GroundContactOptions& options_;
  const PeopleOptions& people_;
  const cv::Mat& labels_;
  cv::Mat& dense_;
  Plane3d plane_in_cam_;
  Eigen::Vector3d up_cam_;
  double focal_ = 0;
  LearnedHead learned_head_ = LearnedHead::kOff;
  bool can_refute_ = false;
  int min_instance_pixels_ = 1, refute_min_points_ = 1;
  std::map<int, LearnedScale> learned_scales_;  // computed on first use
  // The learned widths smoothed within each instance painted per pixel (made on the
  // first one; empty while none is).
  cv::Mat smoothed_widths_;
  std::map<int, double> painted_depth_;  // label -> z painted
};

}  // namespace dnd
