#include "core/error.h"

namespace dnd {
namespace {
std::string Format(const std::string& file, int line, const std::string& message) {
  if (file.empty()) return message;
  if (line > 0) return file + ":" + std::to_string(line) + ": " + message;
  return file + ": " + message;
}
}  // namespace

InputError::InputError(const std::string& file, int line, const std::string& message)
    : std::runtime_error(Format(file, line, message)), file_(file), line_(line) {}

InputError::InputError(const std::string& message) : std::runtime_error(message) {}

void Check(bool condition, const std::string& message) {
  if (!condition) throw InternalError(message);
}

}  // namespace dnd
