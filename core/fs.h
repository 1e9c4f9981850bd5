#pragma once
// File-system helpers shared by every stage.
#include <filesystem>
#include <string>

namespace dnd {

namespace fs = std::filesystem;

// Reads a whole file; throws InputError naming it when it cannot be read.
std::string ReadTextFile(const fs::path& path);
// Writes atomically: to "<path>.tmp.<pid>" then rename. Creates parent folders.
void WriteTextFile(const fs::path& path, const std::string& content);

// Publishes a directory atomically: the caller builds `staging` (from
// MakeStagingDir(final_dir): "<parent>/.<name>.staging.<pid>"), then CommitStagingDir
// renames it onto `final_dir`. An existing `final_dir` is swapped with it in one step
// (renameat2 RENAME_EXCHANGE; where the file system lacks it, moved aside to
// "<final_dir>.old.<pid>" first), so that a kill at any moment leaves either the old
// or the new complete output. On failure, the caller removes `staging`, so a crash or
// error never leaves a half-written output at `final_dir`.
fs::path MakeStagingDir(const fs::path& final_dir);
void CommitStagingDir(const fs::path& staging, const fs::path& final_dir);
// What killed writers left next to `final_dir` (MakeStagingDir calls it): with no
// `final_dir`, a "<final_dir>.old.<pid>" is moved back to it; the other ".old" folders
// and ".<name>.staging.<pid>" folders of processes that no longer run are removed.
void RecoverStagingLeftovers(const fs::path& final_dir);

// RAII guard that removes a staging directory unless Commit() was called.
class StagingDir {
 public:
  explicit StagingDir(const fs::path& final_dir);
  ~StagingDir();
  const fs::path& path() const { return staging_; }
  void Commit();

 private:
  fs::path final_;
  fs::path staging_;
  bool committed_ = false;
};

// A fresh folder "<system temp>/<prefix>_<pid>_<n>" that is removed, with what it
// holds, when the guard goes (however the work in it ends).
class ScopedTempDir {
 public:
  explicit ScopedTempDir(const std::string& prefix);
  ~ScopedTempDir();
  ScopedTempDir(const ScopedTempDir&) = delete;
  ScopedTempDir& operator=(const ScopedTempDir&) = delete;
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

}  // namespace dnd
