#include "core/fs.h"

#include <fcntl.h>
#include <signal.h>
#include <stdio.h>  // renameat2, RENAME_EXCHANGE (glibc >= 2.28)
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <fstream>
#include <limits>
#include <sstream>
#include <vector>

#include "core/error.h"

namespace dnd {

std::string ReadTextFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string(), 0, "cannot read file");
  std::ostringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

void WriteTextFile(const fs::path& path, const std::string& content) {
  if (path.has_parent_path()) fs::create_directories(path.parent_path());
  const fs::path tmp = path.string() + ".tmp." + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw InputError(path.string(), 0, "cannot write file");
    out << content;
    if (!out) throw InputError(path.string(), 0, "write failed");
  }
  fs::rename(tmp, path);
}

namespace {

// A process of that id exists (ours or another user's).
bool PidAlive(long pid) {
  if (pid <= 0 || pid > std::numeric_limits<pid_t>::max()) return false;
  return ::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM;
}

// The pid after `prefix` in `name` (e.g. ".map.staging.1234"), or -1.
long PidAfter(const std::string& name, const std::string& prefix) {
  if (name.size() <= prefix.size() || name.compare(0, prefix.size(), prefix) != 0) return -1;
  long pid = 0;
  for (size_t i = prefix.size(); i < name.size(); ++i) {
    if (name[i] < '0' || name[i] > '9' || pid > 100000000) return -1;
    pid = pid * 10 + (name[i] - '0');
  }
  return pid;
}

std::string StagingPrefix(const fs::path& absolute) { return "." + absolute.filename().string() + ".staging."; }
std::string OldPrefix(const fs::path& absolute) { return absolute.filename().string() + ".old."; }

}  // namespace

void RecoverStagingLeftovers(const fs::path& final_dir) {
  const fs::path absolute = fs::absolute(final_dir).lexically_normal();
  const fs::path parent = absolute.parent_path();
  std::error_code ec;
  if (!fs::is_directory(parent, ec)) return;
  const std::string staging_prefix = StagingPrefix(absolute), old_prefix = OldPrefix(absolute);
  std::vector<fs::path> stale_staging, old_dirs;
  for (fs::directory_iterator it(parent, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    long pid = PidAfter(name, staging_prefix);
    if (pid >= 0 && !PidAlive(pid)) stale_staging.push_back(it->path());
    pid = PidAfter(name, old_prefix);
    if (pid >= 0 && !PidAlive(pid)) old_dirs.push_back(it->path());
  }
  // A writer killed between moving the old output aside and moving the new one in
  // left no output: the old one goes back (the newest, should there be several).
  if (!fs::exists(fs::symlink_status(absolute, ec)) && !old_dirs.empty()) {
    auto newest = std::max_element(old_dirs.begin(), old_dirs.end(), [](const fs::path& a, const fs::path& b) {
      std::error_code e;
      return fs::last_write_time(a, e) < fs::last_write_time(b, e);
    });
    fs::rename(*newest, absolute, ec);
    if (ec) throw InputError(absolute.string(), 0, "cannot restore the previous output from " + newest->string() +
                                                        ": " + ec.message());
    old_dirs.erase(newest);
  }
  for (const auto& p : old_dirs) fs::remove_all(p, ec);
  for (const auto& p : stale_staging) fs::remove_all(p, ec);
}

fs::path MakeStagingDir(const fs::path& final_dir) {
  const fs::path absolute = fs::absolute(final_dir).lexically_normal();
  const fs::path parent = absolute.parent_path();
  fs::create_directories(parent);
  RecoverStagingLeftovers(absolute);
  const fs::path staging = parent / (StagingPrefix(absolute) + std::to_string(::getpid()));
  fs::remove_all(staging);
  fs::create_directories(staging);
  return staging;
}

void CommitStagingDir(const fs::path& staging, const fs::path& final_dir) {
  const fs::path absolute = fs::absolute(final_dir).lexically_normal();
  std::error_code ec;
  if (!fs::exists(fs::symlink_status(absolute, ec))) {
    fs::rename(staging, absolute);
    return;
  }
  // Swap the new output and the old one in one step (Linux renameat2): at every
  // moment `final_dir` holds one complete version. The old one is then at `staging`,
  // removed here, or, after a kill, by the next writer (a stale staging folder).
  if (::renameat2(AT_FDCWD, staging.c_str(), AT_FDCWD, absolute.c_str(), RENAME_EXCHANGE) == 0) {
    fs::remove_all(staging, ec);
    return;
  }
  // File systems without RENAME_EXCHANGE: move the old output aside first. A kill
  // between the two renames leaves `<final_dir>.old.<pid>`, which the next writer's
  // MakeStagingDir (RecoverStagingLeftovers) moves back.
  const fs::path old = absolute.string() + ".old." + std::to_string(::getpid());
  fs::remove_all(old);
  fs::rename(absolute, old);
  try {
    fs::rename(staging, absolute);
  } catch (...) {
    fs::rename(old, absolute, ec);  // put the old one back, then report
    throw;
  }
  fs::remove_all(old, ec);
}

StagingDir::StagingDir(const fs::path& final_dir) : final_(final_dir), staging_(MakeStagingDir(final_dir)) {}

StagingDir::~StagingDir() {
  if (!committed_) {
    std::error_code ec;
    fs::remove_all(staging_, ec);
  }
}

void StagingDir::Commit() {
  CommitStagingDir(staging_, final_);
  committed_ = true;
}

ScopedTempDir::ScopedTempDir(const std::string& prefix) {
  static std::atomic<int> counter{0};
  path_ = fs::temp_directory_path() / (prefix + "_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
  std::error_code ec;
  fs::remove_all(path_, ec);  // a killed process with the same pid left it
  fs::create_directories(path_);
}

ScopedTempDir::~ScopedTempDir() {
  std::error_code ec;
  fs::remove_all(path_, ec);
}

}  // namespace dnd
