#include "datasets/internal/text_parse.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>

#include <fmt/format.h>

#include "core/error.h"

namespace dnd::internal {

std::string Trim(const std::string& s) {
  const char* ws = " \t\r\n";
  const size_t begin = s.find_first_not_of(ws);
  if (begin == std::string::npos) return "";
  const size_t end = s.find_last_not_of(ws);
  return s.substr(begin, end - begin + 1);
}

std::vector<TextLine> DataLines(const std::string& content) {
  std::vector<TextLine> lines;
  size_t pos = 0;
  int number = 0;
  while (pos <= content.size()) {
    size_t end = content.find('\n', pos);
    if (end == std::string::npos) end = content.size();
    ++number;
    std::string text = Trim(content.substr(pos, end - pos));
    if (!text.empty() && text[0] != '#') lines.push_back({number, std::move(text)});
    pos = end + 1;
  }
  return lines;
}

std::vector<std::string> SplitComma(const std::string& line) {
  std::vector<std::string> fields;
  size_t pos = 0;
  while (true) {
    const size_t comma = line.find(',', pos);
    if (comma == std::string::npos) {
      fields.push_back(Trim(line.substr(pos)));
      break;
    }
    fields.push_back(Trim(line.substr(pos, comma - pos)));
    pos = comma + 1;
  }
  return fields;
}

std::vector<std::string> SplitSpace(const std::string& line) {
  std::vector<std::string> fields;
  size_t pos = 0;
  while (pos < line.size()) {
    const size_t begin = line.find_first_not_of(" \t\r", pos);
    if (begin == std::string::npos) break;
    size_t end = line.find_first_of(" \t\r", begin);
    if (end == std::string::npos) end = line.size();
    fields.push_back(line.substr(begin, end - begin));
    pos = end;
  }
  return fields;
}

double ParseDouble(const std::string& field, const std::string& what, const std::string& file,
                   int line) {
  if (field.empty()) throw InputError(file, line, fmt::format("empty {}", what));
  errno = 0;
  char* end = nullptr;
  const double value = std::strtod(field.c_str(), &end);
  if (end != field.c_str() + field.size() || errno == ERANGE || !std::isfinite(value)) {
    throw InputError(file, line, fmt::format("{} is not a finite number: '{}'", what, field));
  }
  return value;
}

int64_t ParseInt64(const std::string& field, const std::string& what, const std::string& file,
                   int line) {
  if (field.empty()) throw InputError(file, line, fmt::format("empty {}", what));
  errno = 0;
  char* end = nullptr;
  const long long value = std::strtoll(field.c_str(), &end, 10);
  if (end != field.c_str() + field.size() || errno == ERANGE) {
    throw InputError(file, line, fmt::format("{} is not an integer: '{}'", what, field));
  }
  return static_cast<int64_t>(value);
}

void CheckCoordinate(double value, const std::string& what, const std::string& file, int line) {
  if (!std::isfinite(value)) throw InputError(file, line, fmt::format("{} is not finite: {}", what, value));
  if (std::abs(value) > kMaxCoordinateM) {
    throw InputError(file, line,
                     fmt::format("{} = {} m is beyond the {:g} m dnd accepts", what, value, kMaxCoordinateM));
  }
}

void CheckPose(const double (&qt)[7], const std::string& file, int line) {
  static const char* names[7] = {"qw", "qx", "qy", "qz", "tx", "ty", "tz"};
  for (int i = 0; i < 7; ++i) {
    if (!std::isfinite(qt[i])) throw InputError(file, line, fmt::format("{} is not finite: {}", names[i], qt[i]));
  }
  const double qnorm = std::sqrt(qt[0] * qt[0] + qt[1] * qt[1] + qt[2] * qt[2] + qt[3] * qt[3]);
  if (!std::isfinite(qnorm)) throw InputError(file, line, "quaternion norm overflows");
  if (qnorm < 1e-12) throw InputError(file, line, "quaternion has zero norm");
  for (int i = 4; i < 7; ++i) CheckCoordinate(qt[i], names[i], file, line);
}

void CheckPathInsideRoot(const std::string& path, const std::string& what, const std::string& file,
                         int line) {
  // Quoted with at most 200 characters: the name may be hostile, and long.
  auto fail = [&](const char* why) {
    throw InputError(file, line,
                     fmt::format("{} '{}' {}", what, path.substr(0, 200), why));
  };
  if (path.empty()) throw InputError(file, line, fmt::format("empty {}", what));
  if (path.find('\0') != std::string::npos) fail("contains a NUL byte");
  const std::filesystem::path rel(path);
  if (rel.is_absolute() || rel.has_root_directory()) fail("must be a relative path");
  for (const std::filesystem::path& part : rel) {
    if (part == "..") fail("must stay inside its folder (no '..')");
  }
  const std::string name = rel.filename().string();
  if (name.empty() || name == ".") fail("must end in a file name");
}

std::string FormatDouble(double value) { return fmt::format("{}", value); }

}  // namespace dnd::internal
