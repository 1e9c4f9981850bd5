#include "depth/people/people_options.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace dnd {

int PixelsOfArea(double area_fraction, const cv::Size& image_size) {
  if (!(area_fraction > 0)) return 0;
  const double pixels = area_fraction * static_cast<double>(image_size.area());
  return static_cast<int>(std::max<long>(1, std::lround(pixels)));
}

std::string PeopleDepthToString(PeopleDepth people) { return people == PeopleDepth::kNetwork ? "network" : "contact"; }

PeopleDepth PeopleDepthFromString(const std::string& name) {
  if (name == "network") return PeopleDepth::kNetwork;
  if (name == "contact") return PeopleDepth::kContact;
  throw InputError("unknown people depth source '" + name + "' (expected contact or network)");
}

std::string PersonDepthSourceToString(PersonDepthSource source) {
  switch (source) {
    case PersonDepthSource::kBackground:
      return "background";
    case PersonDepthSource::kContact:
      return "contact";
    case PersonDepthSource::kHead:
      return "head";
    case PersonDepthSource::kLearnedHead:
      return "learned head";
    case PersonDepthSource::kContactUpperBound:
      return "contact (upper bound)";
    case PersonDepthSource::kRefuted:
      return "refuted";
  }
  return "unknown";
}

bool PeopleOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = "people: " + message;
    return false;
  };
  auto area = [](double f) { return f > 0 && f <= 1; };
  if (!(verification.min_inconsistent >= 0 && verification.min_inconsistent <= 1))
    return fail("verification.min_inconsistent must be in [0, 1]");
  if (verification.min_prior_points < 0 || verification.refute_min_points < 0)
    return fail("verification.min_prior_points and refute_min_points must be >= 0");
  if (growth.pixels < 0 || growth.bridge_pixels < 0 ||
      !(growth.label_probability >= 0 && growth.label_probability <= 1))
    return fail("growth.pixels and growth.bridge_pixels must be >= 0, growth.label_probability in [0, 1]");
  if (!(contact.band >= 0 && contact.band < 1)) return fail("contact.band must be in [0, 1)");
  if (!area(contact.min_instance_area)) return fail("contact.min_instance_area must be in (0, 1] of the image");
  if (!(head.width_m > 0)) return fail("head.width_m must be > 0 metres");
  if (head.min_pixels < 1) return fail("head.min_pixels must be >= 1");
  if (!(head.pixel_width_sigma >= 0)) return fail("head.pixel_width_sigma must be >= 0 pixels");
  if (!(head.contact_scale_check >= 0 && head.contact_scale_check < 1))
    return fail("head.contact_scale_check must be in [0, 1)");
  return true;
}

}  // namespace dnd
