#include "tools/number_checks.h"

#include <cmath>
#include <string>

namespace dnd {
namespace {

CLI::Validator NumberAbove(bool zero_allowed, const std::string& name) {
  return CLI::Validator(
      [zero_allowed](std::string& text) -> std::string {
        double value = 0;
        if (!CLI::detail::lexical_cast(text, value) || !std::isfinite(value)) return text + " is not a number";
        if (zero_allowed ? value >= 0 : value > 0) return {};
        return text + (zero_allowed ? " is negative (give 0 or more)" : " is not positive (give more than 0)");
      },
      name);
}

}  // namespace

CLI::Validator NonNegativeNumber() { return NumberAbove(true, "NONNEGATIVE"); }
CLI::Validator PositiveNumber() { return NumberAbove(false, "POSITIVE"); }

CLI::Validator AtLeast(double least) {
  const std::string bound = CLI::detail::to_string(least);
  return CLI::Validator(
      [least, bound](std::string& text) -> std::string {
        double value = 0;
        if (!CLI::detail::lexical_cast(text, value) || !std::isfinite(value)) return text + " is not a number";
        if (value >= least) return {};
        return text + " is below " + bound + " (give " + bound + " or more)";
      },
      ">= " + bound);
}

}  // namespace dnd
