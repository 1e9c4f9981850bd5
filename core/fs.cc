#include "core/fs.h"

#include <fstream>
#include <sstream>
#include <unistd.h>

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

fs::path MakeStagingDir(const fs::path& final_dir) {
  const fs::path absolute = fs::absolute(final_dir);
  const fs::path parent = absolute.parent_path();
  fs::create_directories(parent);
  const fs::path staging =
      parent / ("." + absolute.filename().string() + ".staging." + std::to_string(::getpid()));
  fs::remove_all(staging);
  fs::create_directories(staging);
  return staging;
}

void CommitStagingDir(const fs::path& staging, const fs::path& final_dir) {
  const fs::path absolute = fs::absolute(final_dir);
  if (fs::exists(absolute)) {
    // Move the old output aside first so that the final rename is atomic and a
    // failure here still leaves one complete version in place.
    const fs::path old = absolute.string() + ".old." + std::to_string(::getpid());
    fs::remove_all(old);
    fs::rename(absolute, old);
    fs::rename(staging, absolute);
    fs::remove_all(old);
  } else {
    fs::rename(staging, absolute);
  }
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

}  // namespace dnd
