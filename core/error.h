#pragma once
// Errors. Two channels (STYLE.md §4): expected algorithmic outcomes are return
// values with a reason; bad input and broken invariants throw one of these, with
// the file (and line) that caused them, so the CLI prints one clear line and exits
// non-zero, and the server answers 400 instead of crashing.
#include <stdexcept>
#include <string>

namespace dnd {

// Bad input: a file that is missing, malformed or inconsistent. `what()` reads
// "<file>:<line>: <message>" (line omitted when 0) so that users can jump to it.
class InputError : public std::runtime_error {
 public:
  InputError(const std::string& file, int line, const std::string& message);
  explicit InputError(const std::string& message);
  const std::string& file() const { return file_; }
  int line() const { return line_; }

 private:
  std::string file_;
  int line_ = 0;
};

// A broken invariant inside dnd (a bug, not the user's fault).
class InternalError : public std::logic_error {
 public:
  using std::logic_error::logic_error;
};

// Throws InternalError with the message when `condition` is false.
void Check(bool condition, const std::string& message);

}  // namespace dnd
