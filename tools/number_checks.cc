#include "tools/number_checks.h"

#include <cmath>
#include <string>

namespace dnd {
namespace {

// A finite number at or above `bound` (above it when `strict`); otherwise the text
// given followed by `refusal`.
CLI::Validator NumberFrom(double bound, bool strict, const std::string& name, const std::string& refusal) {
  return CLI::Validator(
      [bound, strict, refusal](std::string& text) -> std::string {
        double value = 0;
        if (!CLI::detail::lexical_cast(text, value) || !std::isfinite(value)) return text + " is not a number";
        if (strict ? value > bound : value >= bound) return {};
        return text + refusal;
      },
      name);
}

}  // namespace

CLI::Validator NonNegativeNumber() { return NumberFrom(0, false, "NONNEGATIVE", " is negative (give 0 or more)"); }
CLI::Validator PositiveNumber() { return NumberFrom(0, true, "POSITIVE", " is not positive (give more than 0)"); }

CLI::Validator AtLeast(double least) {
  const std::string bound = CLI::detail::to_string(least);
  return NumberFrom(least, false, ">= " + bound, " is below " + bound + " (give " + bound + " or more)");
}

}  // namespace dnd
