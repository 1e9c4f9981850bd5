#include "depth/people/internal/people_painter.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "depth/people/internal/person_head.h"

namespace dnd {
namespace {

// The learned head widths of one instance (`label`, within `box`) smoothed over
// that instance's own pixels with widths (normalised Gaussian convolution of log
// widths), written into `out` there: a mask that merges two people keeps each one's
// scale while one person's noise averages out.
void SmoothInstanceWidths(const cv::Mat& widths, const cv::Mat& labels, int label, const cv::Rect& box, double sigma_px,
                          cv::Mat* out) {
  const int pad = static_cast<int>(std::ceil(3 * sigma_px));
  const cv::Rect padded = cv::Rect(box.x - pad, box.y - pad, box.width + 2 * pad, box.height + 2 * pad) &
                          cv::Rect(0, 0, labels.cols, labels.rows);
  cv::Mat weight(padded.size(), CV_32F, cv::Scalar(0)), value(padded.size(), CV_32F, cv::Scalar(0));
  auto own = [&](int y, int x) { return labels.at<int>(y, x) == label && widths.at<float>(y, x) > 0; };
  for (int v = 0; v < padded.height; ++v)
    for (int u = 0; u < padded.width; ++u) {
      const int y = v + padded.y, x = u + padded.x;
      if (!own(y, x)) continue;
      weight.at<float>(v, u) = 1;
      value.at<float>(v, u) = std::log(widths.at<float>(y, x));
    }
  cv::GaussianBlur(weight, weight, cv::Size(), sigma_px, sigma_px, cv::BORDER_CONSTANT);
  cv::GaussianBlur(value, value, cv::Size(), sigma_px, sigma_px, cv::BORDER_CONSTANT);
  for (int v = 0; v < padded.height; ++v)
    for (int u = 0; u < padded.width; ++u) {
      const int y = v + padded.y, x = u + padded.x;
      if (!own(y, x)) continue;
      const float w = weight.at<float>(v, u);
      if (w > 1e-6f) out->at<float>(y, x) = std::exp(value.at<float>(v, u) / w);
    }
}

}  // namespace

std::map<int, InstancePixels> CollectInstances(const cv::Mat& labels) {
  std::map<int, InstancePixels> instances;
  for (int v = 0; v < labels.rows; ++v)
    for (int u = 0; u < labels.cols; ++u) {
      const int label = labels.at<int>(v, u);
      if (label <= 0) continue;
      auto [it, inserted] = instances.try_emplace(label);
      InstancePixels& p = it->second;
      if (inserted) {
        p.min_y = p.min_x = std::numeric_limits<int>::max();
        p.max_y = p.max_x = -1;
      }
      p.points.emplace_back(u, v);
      p.min_y = std::min(p.min_y, v);
      p.max_y = std::max(p.max_y, v);
      p.min_x = std::min(p.min_x, u);
      p.max_x = std::max(p.max_x, u);
    }
  return instances;
}

PeoplePainter::PeoplePainter(const CompletionInput& input, const GroundContactOptions& options, const cv::Mat& labels,
                             const Plane3d& plane_in_cam, cv::Mat* dense)
    : input_(input),
      options_(options),
      people_(options.people),
      labels_(labels),
      dense_(*dense),
      plane_in_cam_(plane_in_cam) {
  if (!input.person_head_width.empty() &&
      (input.person_head_width.type() != CV_32FC1 || input.person_head_width.size() != input.person_mask.size()))
    throw InputError("ground contact: person_head_width must be CV_32F of the person mask's size");
  learned_head_ = input.person_head_width.empty() ? LearnedHead::kOff : people_.head.learned;
  up_cam_ = plane_in_cam_.normal().normalized();
  focal_ = 0.5 * (input.camera.FocalX() + input.camera.FocalY());
  // The map points the person hides must lie behind it.
  can_refute_ = people_.verification.refute_margin >= 0 && !input.occluded_depth.empty();
  if (can_refute_ &&
      (input.occluded_depth.type() != CV_32FC1 || input.occluded_depth.size() != input.person_mask.size()))
    throw InputError("ground contact: occluded_depth must be CV_32F of the person mask's size");
  min_instance_pixels_ = PixelsOfArea(people_.contact.min_instance_area, labels.size());
  refute_min_points_ = people_.verification.refute_min_points;
}

void PeoplePainter::PaintAll(const std::map<int, InstancePixels>& instances, std::vector<PersonContact>* people) {
  // People whose contact is visible first: those standing behind them are then
  // bounded by their depth.
  for (int pass = 0; pass < 2; ++pass) {
    for (const auto& [label, pixels] : instances) {
      const int count = static_cast<int>(pixels.points.size());
      if (count < min_instance_pixels_) {
        if (pass == 0) {
          PersonContact small;
          small.instance = label;
          small.pixels = count;
          people->push_back(small);
        }
        continue;
      }
      Measurement m = Measure(label, pixels);
      CheckContactAgainstLearnedScale(label, pixels, &m);
      if ((pass == 0) == m.feet_hidden) continue;  // hidden feet wait for the second pass
      Place(label, pixels, &m);
      people->push_back(m.contact);
    }
  }
}

PeoplePainter::Measurement PeoplePainter::Measure(int label, const InstancePixels& pixels) const {
  Measurement m;
  PersonContact& contact = m.contact;
  contact.instance = label;
  contact.pixels = static_cast<int>(pixels.points.size());
  const int band = std::max(0, static_cast<int>(people_.contact.band * (pixels.max_y - pixels.min_y + 1)));
  std::vector<int> xs;
  // Per row the longest run of the instance's pixels: a mask that merges two
  // people would otherwise add their widths (points are in raster order).
  m.row_width.assign(pixels.max_y - pixels.min_y + 1, 0);
  int run = 0;
  for (size_t k = 0; k < pixels.points.size(); ++k) {
    const cv::Point& p = pixels.points[k];
    if (p.y >= pixels.max_y - band) xs.push_back(p.x);
    const bool continues = k > 0 && pixels.points[k - 1].y == p.y && pixels.points[k - 1].x == p.x - 1;
    run = continues ? run + 1 : 1;
    int& width = m.row_width[p.y - pixels.min_y];
    width = std::max(width, run);
  }
  std::nth_element(xs.begin(), xs.begin() + xs.size() / 2, xs.end());
  // The contact lies at the lower edge of the lowest pixels, half a pixel below
  // their centres.
  contact.contact_pixel = Eigen::Vector2d(xs[xs.size() / 2], pixels.max_y + 0.5);
  contact.touches_border = pixels.max_y >= labels_.rows - 1;
  for (const cv::Point& p : pixels.points) {
    if (p.y != pixels.max_y) continue;
    for (int v = p.y + 1; v <= std::min(labels_.rows - 1, p.y + 2); ++v) {
      const int below = labels_.at<int>(v, p.x);
      if (below > 0 && below != label) {
        contact.occluded_below = true;
        if (auto it = painted_depth_.find(below); it != painted_depth_.end())
          m.occluder_depth = std::max(m.occluder_depth, it->second);
      }
    }
  }
  m.ray = input_.camera.CamFromImg(contact.contact_pixel);
  m.ray_floor_t = plane_in_cam_.IntersectRay(Eigen::Vector3d::Zero(), m.ray).value_or(-1.0);
  if (m.ray_floor_t >= options_.min_depth && m.ray_floor_t <= options_.max_depth) contact.contact_depth = m.ray_floor_t;
  m.feet_hidden = contact.touches_border || contact.occluded_below;
  return m;
}

void PeoplePainter::CheckContactAgainstLearnedScale(int label, const InstancePixels& pixels, Measurement* m) {
  // Lowest pixels that are no feet: a very near person whose mask falls apart
  // leaves a head fragment above the floor, whose "contact" lies metres behind
  // it. The learned head widths then put it far nearer than that contact.
  const PersonHeadOptions& head = people_.head;
  if (m->feet_hidden || learned_head_ == LearnedHead::kOff || !(head.contact_scale_check > 0) ||
      !(m->contact.contact_depth > 0))
    return;
  const LearnedScale& scale = ScaleOf(label, pixels);
  if (!(scale.median_width > 0)) return;
  const double head_depth = focal_ * head.width_m / scale.median_width;
  if (head_depth < head.contact_scale_check * m->contact.contact_depth) {
    m->feet_hidden = true;
    m->contact.contact_depth = 0;  // no upper bound either
  }
}

void PeoplePainter::Place(int label, const InstancePixels& pixels, Measurement* m) {
  PersonContact& contact = m->contact;
  Eigen::Vector3d anchor = Eigen::Vector3d::Zero();
  if (!m->feet_hidden && contact.contact_depth > 0) {
    anchor = m->ray * m->ray_floor_t;
    contact.depth_source = PersonDepthSource::kContact;
  } else if (m->feet_hidden && learned_head_ != LearnedHead::kOff && PlaceByLearnedHead(label, pixels, m)) {
    return;
  }
  if (contact.depth_source == PersonDepthSource::kBackground && m->feet_hidden)
    anchor = AnchorFromMeasuredHead(pixels, m);
  if (contact.depth_source == PersonDepthSource::kBackground) return;
  if (Refuted(pixels, anchor.z())) {
    contact.depth_source = PersonDepthSource::kRefuted;
  } else if (PaintBillboard(pixels, anchor)) {
    contact.depth = anchor.z();
    painted_depth_[label] = anchor.z();
  } else {
    contact.depth_source = PersonDepthSource::kBackground;
  }
}

bool PeoplePainter::PlaceByLearnedHead(int label, const InstancePixels& pixels, Measurement* m) {
  // The segmenter's head widths, per pixel: they stay right where the mask merges
  // this person with others or cuts the head.
  const LearnedScale& scale = ScaleOf(label, pixels);
  if (!(scale.median_width > 0)) return false;
  const PersonHeadOptions& head = people_.head;
  PersonContact& contact = m->contact;
  auto clamp_depth = [&](double z) {
    z = std::max(z, m->occluder_depth);
    if (contact.contact_depth > 0) z = std::min(z, contact.contact_depth);
    return std::clamp(z, options_.min_depth, options_.max_depth);
  };
  const double z = clamp_depth(focal_ * head.width_m / scale.median_width);
  contact.head_width_px = scale.median_width;
  if (Refuted(pixels, z)) {
    contact.depth_source = PersonDepthSource::kRefuted;
    return true;
  }
  contact.depth_source = PersonDepthSource::kLearnedHead;
  contact.depth = z;
  painted_depth_[label] = z;
  const bool per_pixel =
      learned_head_ == LearnedHead::kPixel || (learned_head_ == LearnedHead::kInstance && head.per_pixel_spread > 0 &&
                                               scale.log_spread > head.per_pixel_spread);
  if (per_pixel && head.pixel_width_sigma > 0) {
    if (smoothed_widths_.empty()) smoothed_widths_ = input_.person_head_width.clone();
    SmoothInstanceWidths(input_.person_head_width, labels_, label, pixels.Box(), head.pixel_width_sigma,
                         &smoothed_widths_);
  }
  const cv::Mat& pixel_widths = smoothed_widths_.empty() ? input_.person_head_width : smoothed_widths_;
  for (const cv::Point& p : pixels.points) {
    double zp = z;
    if (per_pixel) {
      const float w = pixel_widths.at<float>(p.y, p.x);
      if (w > 0) zp = clamp_depth(focal_ * head.width_m / w);
    }
    dense_.at<float>(p.y, p.x) = static_cast<float>(zp);
  }
  return true;
}

Eigen::Vector3d PeoplePainter::AnchorFromMeasuredHead(const InstancePixels& pixels, Measurement* m) const {
  PersonContact& contact = m->contact;
  const PersonHead head = MeasureHead(m->row_width, pixels.min_y);
  const int best = head.width_px, best_row = head.row;
  // A head cut by the top row still counts when its neck is in view: its width is
  // at most the head's, so the depth it gives is at least the true one, and the
  // contact's bound caps it (a near person with feet and crown out of view was
  // painted at that bound, 3-4x too far: docs/mapping.md, `small` from images).
  const bool head_visible = (pixels.min_y > 0 || head.neck) && best >= people_.head.min_pixels;
  if (head_visible) {
    contact.head_width_px = best;
    double z = focal_ * people_.head.width_m / best;
    z = std::max(z, m->occluder_depth);
    if (contact.contact_depth > 0) z = std::min(z, contact.contact_depth);
    std::vector<int> head_xs;
    for (const cv::Point& p : pixels.points)
      if (p.y == best_row) head_xs.push_back(p.x);
    std::nth_element(head_xs.begin(), head_xs.begin() + head_xs.size() / 2, head_xs.end());
    contact.depth_source = PersonDepthSource::kHead;
    return input_.camera.CamFromImg({head_xs[head_xs.size() / 2], best_row}) * z;
  }
  if (contact.contact_depth > 0) {
    contact.depth_source = PersonDepthSource::kContactUpperBound;
    return m->ray * std::max(m->ray_floor_t, m->occluder_depth);
  }
  return Eigen::Vector3d::Zero();
}

bool PeoplePainter::PaintBillboard(const InstancePixels& pixels, const Eigen::Vector3d& anchor) {
  if (!(anchor.z() >= options_.min_depth && anchor.z() <= options_.max_depth)) return false;
  Eigen::Vector3d normal = anchor - anchor.dot(up_cam_) * up_cam_;
  const bool billboard = people_.painting.vertical_billboard && normal.norm() > 1e-6;
  if (billboard) normal.normalize();
  const double offset = billboard ? normal.dot(anchor) : 0.0;
  for (const cv::Point& p : pixels.points) {
    double depth = anchor.z();
    if (billboard) {
      const Eigen::Vector3d r = input_.camera.CamFromImg({p.x, p.y});
      const double nr = normal.dot(r);
      const double s = nr > 1e-9 ? offset / nr : -1.0;
      if (s >= options_.min_depth && s <= options_.max_depth) depth = s;
    }
    dense_.at<float>(p.y, p.x) = static_cast<float>(depth);
  }
  return true;
}

bool PeoplePainter::Refuted(const InstancePixels& pixels, double z) const {
  if (!can_refute_) return false;
  std::vector<float> hidden;
  for (const cv::Point& p : pixels.points)
    if (const float d = input_.occluded_depth.at<float>(p.y, p.x); d > 0) hidden.push_back(d);
  if (static_cast<int>(hidden.size()) < refute_min_points_) return false;
  std::nth_element(hidden.begin(), hidden.begin() + hidden.size() / 2, hidden.end());
  return hidden[hidden.size() / 2] < (1 + people_.verification.refute_margin) * z;
}

const PeoplePainter::LearnedScale& PeoplePainter::ScaleOf(int label, const InstancePixels& pixels) {
  auto [it, inserted] = learned_scales_.try_emplace(label);
  LearnedScale& scale = it->second;
  if (!inserted) return scale;
  std::vector<float> widths;
  widths.reserve(pixels.points.size());
  for (const cv::Point& p : pixels.points)
    if (const float w = input_.person_head_width.at<float>(p.y, p.x); w > 0) widths.push_back(w);
  if (widths.size() * 2 < pixels.points.size()) return scale;
  std::nth_element(widths.begin(), widths.begin() + widths.size() / 2, widths.end());
  scale.median_width = widths[widths.size() / 2];
  if (learned_head_ == LearnedHead::kInstance && people_.head.per_pixel_spread > 0) {
    const auto p10 = widths.begin() + widths.size() / 10, p90 = widths.begin() + widths.size() * 9 / 10;
    std::nth_element(widths.begin(), p10, widths.end());
    const double low = *p10;
    std::nth_element(p10, p90, widths.end());  // may move *p10
    scale.log_spread = std::log(*p90 / low);
  }
  return scale;
}

}  // namespace dnd
