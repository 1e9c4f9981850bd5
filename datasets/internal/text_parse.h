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

// Largest |coordinate| in metres that a pose translation or a 3D point may have: 10^8 m
// (past the Moon). Values beyond it are finite but meaningless for a venue, and they
// become inf/NaN once squared, multiplied by an intrinsic or stored as float, which
// later crashes nearest-neighbour searches (issue 23).
inline constexpr double kMaxCoordinateM = 1e8;

// Checks a coordinate already parsed (binary files carry raw doubles): finite and
// within kMaxCoordinateM. Throws InputError(file, line) naming `what` and the value.
void CheckCoordinate(double value, const std::string& what, const std::string& file, int line);
// Checks a pose as stored (qw, qx, qy, qz, tx, ty, tz, the order of kapture and
// COLMAP): every value finite, the quaternion's norm finite and at least 1e-12 (it is
// normalised when used), translations within kMaxCoordinateM.
void CheckPose(const double (&qt)[7], const std::string& file, int line);

// Shortest decimal form that reads back to the same double.
std::string FormatDouble(double value);

}  // namespace dnd::internal
