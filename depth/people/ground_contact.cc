#include "depth/people/ground_contact.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "depth/people/internal/person_head.h"

namespace dnd {

bool GroundContactOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (!background.Check(why)) return false;
  if (!(contact_band >= 0 && contact_band < 1)) return fail("contact_band must be in [0, 1)");
  if (min_instance_pixels < 1) return fail("min_instance_pixels must be >= 1");
  if (!(head_width > 0)) return fail("head_width must be > 0 metres");
  if (min_head_pixels < 1) return fail("min_head_pixels must be >= 1");
  if (refute_min_points < 1) return fail("refute_min_points must be >= 1");
  if (!(pixel_width_sigma >= 0)) return fail("pixel_width_sigma must be >= 0 pixels");
  if (!(contact_scale_check >= 0 && contact_scale_check < 1)) return fail("contact_scale_check must be in [0, 1)");
  if (!(min_depth > 0 && max_depth > min_depth)) return fail("need 0 < min_depth < max_depth");
  return true;
}

namespace {

// Instance labels: 16-bit masks carry them; 8-bit masks are split into
// connected components.
cv::Mat InstanceLabels(const cv::Mat& mask) {
  cv::Mat labels;
  if (mask.type() == CV_16UC1) {
    mask.convertTo(labels, CV_32S);
  } else if (mask.type() == CV_8UC1) {
    cv::connectedComponents(mask > 0, labels, 8, CV_32S);
  } else {
    throw InputError("person_mask must be CV_16UC1 or CV_8UC1");
  }
  return labels;
}

std::optional<Plane3d> ChooseFloor(const CompletionInput& input, const GroundContactOptions& options,
                                   std::string* source) {
  if (input.floor_plane_in_world) {
    *source = "input";
    return *input.floor_plane_in_world;
  }
  std::vector<Eigen::Vector3d> points_in_world;
  const Rigid3d world_from_cam = input.cam_from_world.Inverse();
  for (int v = 0; v < input.sparse_depth.rows; ++v)
    for (int u = 0; u < input.sparse_depth.cols; ++u) {
      const float d = input.sparse_depth.at<float>(v, u);
      if (d > 0) points_in_world.push_back(world_from_cam * (input.camera.CamFromImg({u, v}) * d));
    }
  if (const std::optional<Eigen::Vector3d> up = CameraUpDirection({input.cam_from_world}))
    if (const std::optional<FloorPlane> floor = EstimateFloorPlane(points_in_world, *up, options.floor)) {
      *source = "estimated";
      return floor->plane;
    }
  *source = "none";
  return std::nullopt;
}

void CheckPersonMaskSize(const CompletionInput& input) {
  if (!input.person_mask.empty() && input.person_mask.size() != input.sparse_depth.size())
    throw InputError("ground contact: person_mask size differs from the depth's");
}

}  // namespace

int RestoreRefutedOccluders(CompletionInput* input, const GroundContactOptions& options,
                            std::vector<PersonContact>* refuted) {
  if (input->person_mask.empty() || input->occluded_depth.empty() || options.refute_margin < 0) return 0;
  CheckPersonMaskSize(*input);
  // New buffers: the input's mats usually share theirs with the caller's.
  const cv::Mat labels = InstanceLabels(input->person_mask);
  input->person_mask = cv::Mat();
  labels.convertTo(input->person_mask, CV_16U);
  input->sparse_depth = input->sparse_depth.clone();
  cv::Mat scratch(input->sparse_depth.size(), CV_32F, cv::Scalar(0));
  GroundContactReport report;
  PaintPeopleAtGroundContact(*input, options, &scratch, &report);
  int restored = 0;
  for (const PersonContact& person : report.people) {
    if (person.depth_source != "refuted") continue;
    const cv::Mat pixels = input->person_mask == person.instance;
    input->occluded_depth.copyTo(input->sparse_depth, pixels & (input->occluded_depth > 0));
    input->person_mask.setTo(0, pixels);
    if (refuted) refuted->push_back(person);
    ++restored;
  }
  return restored;
}

cv::Mat GroundContactComplete(const CompletionInput& given, const GroundContactOptions& options,
                              GroundContactReport* report) {
  std::string why;
  if (!options.Check(&why)) throw InputError("GroundContactOptions: " + why);
  if (given.sparse_depth.type() != CV_32FC1) throw InputError("GroundContactComplete: depth must be CV_32FC1");
  CheckPersonMaskSize(given);
  CompletionInput input = given;
  std::vector<PersonContact> refuted;
  RestoreRefutedOccluders(&input, options, &refuted);
  cv::Mat background_prior = input.sparse_depth.clone();
  if (!input.person_mask.empty()) background_prior.setTo(0, input.person_mask > 0);
  cv::Mat dense = IpBasicComplete(background_prior, options.background);
  PaintPeopleAtGroundContact(input, options, &dense, report);
  if (report) report->people.insert(report->people.end(), refuted.begin(), refuted.end());
  return dense;
}

namespace {

// The learned head widths of one instance (`label`, within `box`) smoothed over
// that instance's own pixels with widths (normalised Gaussian convolution of log
// widths), written into `out` there: a mask that merges two people keeps each one's
// scale while one person's noise averages out.
void SmoothInstanceWidths(const cv::Mat& widths, const cv::Mat& labels, int label, const cv::Rect& box,
                          double sigma_px, cv::Mat* out) {
  const int pad = static_cast<int>(std::ceil(3 * sigma_px));
  const cv::Rect padded =
      cv::Rect(box.x - pad, box.y - pad, box.width + 2 * pad, box.height + 2 * pad) & cv::Rect(0, 0, labels.cols, labels.rows);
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

void PaintPeopleAtGroundContact(const CompletionInput& input, const GroundContactOptions& options, cv::Mat* dense_out,
                                GroundContactReport* report) {
  std::string why;
  if (!options.Check(&why)) throw InputError("GroundContactOptions: " + why);
  if (!dense_out || dense_out->type() != CV_32FC1 || dense_out->size() != input.sparse_depth.size())
    throw InputError("PaintPeopleAtGroundContact: depth must be CV_32FC1 of the prior's size");
  CheckPersonMaskSize(input);
  const bool has_mask = !input.person_mask.empty();
  cv::Mat& dense = *dense_out;
  GroundContactReport local_report;
  GroundContactReport& out = report ? *report : local_report;
  out.people.clear();
  if (!has_mask) return;

  out.floor_plane_in_world = ChooseFloor(input, options, &out.floor_source);
  if (!out.floor_plane_in_world) return;
  const Plane3d plane_in_cam = input.cam_from_world * *out.floor_plane_in_world;

  const cv::Mat labels = InstanceLabels(input.person_mask);
  struct Pixels {
    std::vector<cv::Point> points;
    int min_y = std::numeric_limits<int>::max(), max_y = -1;
    int min_x = std::numeric_limits<int>::max(), max_x = -1;
  };
  std::map<int, Pixels> instances;
  for (int v = 0; v < labels.rows; ++v)
    for (int u = 0; u < labels.cols; ++u) {
      const int label = labels.at<int>(v, u);
      if (label <= 0) continue;
      Pixels& p = instances[label];
      p.points.emplace_back(u, v);
      p.min_y = std::min(p.min_y, v);
      p.max_y = std::max(p.max_y, v);
      p.min_x = std::min(p.min_x, u);
      p.max_x = std::max(p.max_x, u);
    }

  if (!input.person_head_width.empty() &&
      (input.person_head_width.type() != CV_32FC1 || input.person_head_width.size() != input.person_mask.size()))
    throw InputError("ground contact: person_head_width must be CV_32F of the person mask's size");
  const LearnedHead learned_head = input.person_head_width.empty() ? LearnedHead::kOff : options.learned_head;
  // The segmenter's scale of an instance, computed once on first use: the median of
  // its learned head widths (0 when fewer than half its pixels have one) and, for
  // the spread rule, the 10th-90th percentile spread of their logs.
  struct LearnedScale {
    double median_width = 0, log_spread = 0;
  };
  std::map<int, LearnedScale> learned_scales;
  auto learned_scale = [&](int label, const Pixels& pixels) -> const LearnedScale& {
    auto [it, inserted] = learned_scales.try_emplace(label);
    LearnedScale& scale = it->second;
    if (!inserted) return scale;
    std::vector<float> widths;
    widths.reserve(pixels.points.size());
    for (const cv::Point& p : pixels.points)
      if (const float w = input.person_head_width.at<float>(p.y, p.x); w > 0) widths.push_back(w);
    if (widths.size() * 2 < pixels.points.size()) return scale;
    std::nth_element(widths.begin(), widths.begin() + widths.size() / 2, widths.end());
    scale.median_width = widths[widths.size() / 2];
    if (learned_head == LearnedHead::kInstance && options.per_pixel_spread > 0) {
      const auto p10 = widths.begin() + widths.size() / 10, p90 = widths.begin() + widths.size() * 9 / 10;
      std::nth_element(widths.begin(), p10, widths.end());
      const double low = *p10;
      std::nth_element(p10, p90, widths.end());  // may move *p10
      scale.log_spread = std::log(*p90 / low);
    }
    return scale;
  };
  // The learned widths smoothed within each instance painted per pixel (made on the
  // first one; empty while none is).
  cv::Mat smoothed_widths;
  const Eigen::Vector3d up_cam = plane_in_cam.normal().normalized();
  const double focal = 0.5 * (input.camera.FocalX() + input.camera.FocalY());
  // Paints the person as a vertical billboard through `anchor` (camera
  // coordinates) facing the camera; returns false when the anchor is unusable.
  auto paint = [&](const Pixels& pixels, const Eigen::Vector3d& anchor) {
    if (!(anchor.z() >= options.min_depth && anchor.z() <= options.max_depth)) return false;
    Eigen::Vector3d normal = anchor - anchor.dot(up_cam) * up_cam;
    const bool billboard = options.vertical_billboard && normal.norm() > 1e-6;
    if (billboard) normal.normalize();
    const double offset = billboard ? normal.dot(anchor) : 0.0;
    for (const cv::Point& p : pixels.points) {
      double depth = anchor.z();
      if (billboard) {
        const Eigen::Vector3d r = input.camera.CamFromImg({p.x, p.y});
        const double nr = normal.dot(r);
        const double s = nr > 1e-9 ? offset / nr : -1.0;
        if (s >= options.min_depth && s <= options.max_depth) depth = s;
      }
      dense.at<float>(p.y, p.x) = static_cast<float>(depth);
    }
    return true;
  };

  // The map points the person hides must lie behind it.
  const bool can_refute = options.refute_margin >= 0 && !input.occluded_depth.empty();
  if (can_refute && (input.occluded_depth.type() != CV_32FC1 || input.occluded_depth.size() != input.person_mask.size()))
    throw InputError("ground contact: occluded_depth must be CV_32F of the person mask's size");
  auto refuted = [&](const Pixels& pixels, double z) {
    if (!can_refute) return false;
    std::vector<float> hidden;
    for (const cv::Point& p : pixels.points)
      if (const float d = input.occluded_depth.at<float>(p.y, p.x); d > 0) hidden.push_back(d);
    if (static_cast<int>(hidden.size()) < options.refute_min_points) return false;
    std::nth_element(hidden.begin(), hidden.begin() + hidden.size() / 2, hidden.end());
    return hidden[hidden.size() / 2] < (1 + options.refute_margin) * z;
  };

  // People whose contact is visible first: those standing behind them are then
  // bounded by their depth.
  std::map<int, double> painted_depth;
  for (int pass = 0; pass < 2; ++pass) {
    for (auto& [label, pixels] : instances) {
      PersonContact contact;
      contact.instance = label;
      contact.pixels = static_cast<int>(pixels.points.size());
      contact.depth_source = "background";
      if (contact.pixels < options.min_instance_pixels) {
        if (pass == 0) out.people.push_back(contact);
        continue;
      }
      const int band = std::max(0, static_cast<int>(options.contact_band * (pixels.max_y - pixels.min_y + 1)));
      std::vector<int> xs;
      // Per row the longest run of the instance's pixels: a mask that merges two
      // people would otherwise add their widths (points are in raster order).
      std::vector<int> row_width(pixels.max_y - pixels.min_y + 1, 0);
      int run = 0;
      for (size_t k = 0; k < pixels.points.size(); ++k) {
        const cv::Point& p = pixels.points[k];
        if (p.y >= pixels.max_y - band) xs.push_back(p.x);
        const bool continues = k > 0 && pixels.points[k - 1].y == p.y && pixels.points[k - 1].x == p.x - 1;
        run = continues ? run + 1 : 1;
        int& width = row_width[p.y - pixels.min_y];
        width = std::max(width, run);
      }
      std::nth_element(xs.begin(), xs.begin() + xs.size() / 2, xs.end());
      // The contact lies at the lower edge of the lowest pixels, half a pixel below
      // their centres.
      contact.contact_pixel = Eigen::Vector2d(xs[xs.size() / 2], pixels.max_y + 0.5);
      contact.touches_border = pixels.max_y >= labels.rows - 1;
      double occluder_depth = 0;
      for (const cv::Point& p : pixels.points) {
        if (p.y != pixels.max_y) continue;
        for (int v = p.y + 1; v <= std::min(labels.rows - 1, p.y + 2); ++v) {
          const int below = labels.at<int>(v, p.x);
          if (below > 0 && below != label) {
            contact.occluded_below = true;
            if (auto it = painted_depth.find(below); it != painted_depth.end())
              occluder_depth = std::max(occluder_depth, it->second);
          }
        }
      }
      const Eigen::Vector3d ray = input.camera.CamFromImg(contact.contact_pixel);
      const double t = plane_in_cam.IntersectRay(Eigen::Vector3d::Zero(), ray).value_or(-1.0);
      if (t >= options.min_depth && t <= options.max_depth) contact.contact_depth = t;
      bool feet_hidden = contact.touches_border || contact.occluded_below;
      // Lowest pixels that are no feet: a very near person whose mask falls apart
      // leaves a head fragment above the floor, whose "contact" lies metres behind
      // it. The learned head widths then put it far nearer than that contact.
      if (!feet_hidden && learned_head != LearnedHead::kOff && options.contact_scale_check > 0 &&
          contact.contact_depth > 0) {
        const LearnedScale& scale = learned_scale(label, pixels);
        if (scale.median_width > 0) {
          const double head_depth = focal * options.head_width / scale.median_width;
          if (head_depth < options.contact_scale_check * contact.contact_depth) {
            feet_hidden = true;
            contact.contact_depth = 0;  // no upper bound either
          }
        }
      }
      if ((pass == 0) == feet_hidden) continue;  // hidden feet wait for the second pass

      Eigen::Vector3d anchor = Eigen::Vector3d::Zero();
      if (!feet_hidden && contact.contact_depth > 0) {
        anchor = ray * t;
        contact.depth_source = "contact";
      } else if (feet_hidden && learned_head != LearnedHead::kOff) {
        // The segmenter's head widths, per pixel: they stay right where the mask
        // merges this person with others or cuts the head.
        const LearnedScale& scale = learned_scale(label, pixels);
        if (scale.median_width > 0) {
          const double median_width = scale.median_width;
          auto clamp_depth = [&](double z) {
            z = std::max(z, occluder_depth);
            if (contact.contact_depth > 0) z = std::min(z, contact.contact_depth);
            return std::clamp(z, options.min_depth, options.max_depth);
          };
          const double z = clamp_depth(focal * options.head_width / median_width);
          contact.head_width_px = median_width;
          if (refuted(pixels, z)) {
            contact.depth_source = "refuted";
            out.people.push_back(contact);
            continue;
          }
          contact.depth_source = "learned head";
          contact.depth = z;
          painted_depth[label] = z;
          const bool per_pixel =
              learned_head == LearnedHead::kPixel ||
              (learned_head == LearnedHead::kInstance && options.per_pixel_spread > 0 &&
               scale.log_spread > options.per_pixel_spread);
          if (per_pixel && options.pixel_width_sigma > 0) {
            if (smoothed_widths.empty()) smoothed_widths = input.person_head_width.clone();
            const cv::Rect box(pixels.min_x, pixels.min_y, pixels.max_x - pixels.min_x + 1,
                               pixels.max_y - pixels.min_y + 1);
            SmoothInstanceWidths(input.person_head_width, labels, label, box, options.pixel_width_sigma,
                                 &smoothed_widths);
          }
          const cv::Mat& pixel_widths = smoothed_widths.empty() ? input.person_head_width : smoothed_widths;
          for (const cv::Point& p : pixels.points) {
            double zp = z;
            if (per_pixel) {
              const float w = pixel_widths.at<float>(p.y, p.x);
              if (w > 0) zp = clamp_depth(focal * options.head_width / w);
            }
            dense.at<float>(p.y, p.x) = static_cast<float>(zp);
          }
          out.people.push_back(contact);
          continue;
        }
      }
      if (contact.depth_source == "background" && feet_hidden) {
        const PersonHead head = MeasureHead(row_width, pixels.min_y);
        const int best = head.width_px, best_row = head.row;
        const bool head_visible = pixels.min_y > 0 && best >= options.min_head_pixels;
        if (head_visible) {
          contact.head_width_px = best;
          double z = focal * options.head_width / best;
          z = std::max(z, occluder_depth);
          if (contact.contact_depth > 0) z = std::min(z, contact.contact_depth);
          std::vector<int> head_xs;
          for (const cv::Point& p : pixels.points)
            if (p.y == best_row) head_xs.push_back(p.x);
          std::nth_element(head_xs.begin(), head_xs.begin() + head_xs.size() / 2, head_xs.end());
          anchor = input.camera.CamFromImg({head_xs[head_xs.size() / 2], best_row}) * z;
          contact.depth_source = "head";
        } else if (contact.contact_depth > 0) {
          anchor = ray * std::max(t, occluder_depth);
          contact.depth_source = "contact (upper bound)";
        }
      }
      if (contact.depth_source != "background" && refuted(pixels, anchor.z())) {
        contact.depth_source = "refuted";
      } else if (contact.depth_source != "background" && paint(pixels, anchor)) {
        contact.depth = anchor.z();
        painted_depth[label] = anchor.z();
      } else {
        contact.depth_source = "background";
      }
      out.people.push_back(contact);
    }
  }
}

std::vector<PersonDepth> PersonDepths(const GroundContactReport& report) {
  std::vector<PersonDepth> people;
  people.reserve(report.people.size());
  for (const PersonContact& p : report.people) people.push_back({p.instance, p.pixels, p.depth, p.depth_source});
  std::sort(people.begin(), people.end(),
            [](const PersonDepth& a, const PersonDepth& b) { return a.instance < b.instance; });
  return people;
}

}  // namespace dnd
