#pragma once
// Small strict parsers for the line-based text formats of datasets/ (kapture,
// COLMAP text, TUM). Every failure throws InputError(file, line, message), so a bad
// file is reported where it is bad.
#include <cstdint>
#include <string>
#include <vector>

namespace dnd::internal {

// One non-empty, non-comment line of a text file with its 1-based line number.
struct TextLine {
  int number = 0;
  std::string text;  // trimmed
};

// Splits content into trimmed lines, dropping empty ones and those starting with '#'.
std::vector<TextLine> DataLines(const std::string& content);

std::string Trim(const std::string& s);
// kapture's separator: ',' with optional surrounding spaces. Fields are trimmed.
std::vector<std::string> SplitComma(const std::string& line);
// COLMAP/TUM separator: runs of spaces or tabs.
std::vector<std::string> SplitSpace(const std::string& line);

// Strict conversions: the whole field must be consumed.
double ParseDouble(const std::string& field, const std::string& what, const std::string& file,
                   int line);
int64_t ParseInt64(const std::string& field, const std::string& what, const std::string& file,
                   int line);

// A path read from `file` (a kapture record path, a COLMAP image name) that dnd joins
// to a root folder, to read from or to write to (dnd import colmap copies images to
// <out>/.../<name>): it must name a file inside that root, whatever the file says.
// Throws InputError(file, line) unless it is non-empty, relative, free of NUL bytes
// and of ".." components, and ends in a file name (not "", "." or a trailing '/').
// Symbolic links inside the root are not followed here: the root is the user's.
void CheckPathInsideRoot(const std::string& path, const std::string& what, const std::string& file,
                         int line);

// Shortest decimal form that reads back to the same double.
std::string FormatDouble(double value);

}  // namespace dnd::internal
