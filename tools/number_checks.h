#pragma once
// Checks for numeric flags whose refusals read as sentences: CLI11's own
// NonNegativeNumber / PositiveNumber refuse "-1" with their upper bound,
// std::numeric_limits<double>::max(), printed in full (over 300 digits).
#include <CLI/CLI.hpp>

namespace dnd {

// ">= 0", shown in --help as NONNEGATIVE.
CLI::Validator NonNegativeNumber();
// "> 0", shown in --help as POSITIVE.
CLI::Validator PositiveNumber();
// ">= least", shown in --help as ">= least"; the refusal names the bound.
CLI::Validator AtLeast(double least);

}  // namespace dnd
