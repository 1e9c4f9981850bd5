#include "mapping/colmap_driver.h"

#include <sys/wait.h>

#include <cstdlib>
#include <deque>
#include <fstream>
#include <sstream>

#include <SQLiteCpp/SQLiteCpp.h>
#include <fmt/format.h>

#include "core/error.h"
#include "datasets/colmap_model.h"

namespace dnd {
namespace {

std::string ShellQuote(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'') out += "'\\''";
    else out += c;
  }
  return out + "'";
}

std::string LogTail(const fs::path& log, int lines) {
  std::ifstream in(log);
  std::deque<std::string> tail;
  std::string line;
  while (std::getline(in, line)) {
    tail.push_back(line);
    if (static_cast<int>(tail.size()) > lines) tail.pop_front();
  }
  std::string out;
  for (const std::string& l : tail) out += "\n  | " + l;
  return out.empty() ? "\n  | (empty log)" : out;
}

}  // namespace

bool ColmapDriverOptions::Check(std::string* why) const {
  if (binary.empty()) {
    if (why) *why = "COLMAP binary name is empty";
    return false;
  }
  if (threads < 0 || log_tail_lines < 0) {
    if (why) *why = "threads and log_tail_lines must be >= 0";
    return false;
  }
  return true;
}

ColmapDriver::ColmapDriver(const ColmapDriverOptions& options, fs::path workspace)
    : options_(options), workspace_(std::move(workspace)) {
  std::string why;
  if (!options_.Check(&why)) throw InputError("COLMAP options: " + why);
  fs::create_directories(workspace_ / "logs");
}

std::string ColmapDriver::NumThreadsArg() const {
  return options_.threads > 0 ? std::to_string(options_.threads) : "-1";
}

void ColmapDriver::Run(const std::string& command,
                       const std::vector<std::pair<std::string, std::string>>& args) const {
  const fs::path log = workspace_ / "logs" / (command + ".log");
  std::ostringstream cmd;
  // Headless: Debian's COLMAP links Qt even for CLI commands.
  cmd << "QT_QPA_PLATFORM=offscreen " << ShellQuote(options_.binary) << " " << ShellQuote(command)
      << " --log_to_stderr 1";
  for (const auto& [key, value] : args) cmd << " " << ShellQuote("--" + key) << " " << ShellQuote(value);
  cmd << " > " << ShellQuote(log.string()) << " 2>&1";
  const int status = std::system(cmd.str().c_str());
  std::string failure;
  if (status == -1) {
    failure = "could not start a shell";
  } else if (WIFSIGNALED(status)) {
    failure = fmt::format("was killed by signal {}", WTERMSIG(status));
  } else if (WIFEXITED(status) && WEXITSTATUS(status) == 127) {
    failure = fmt::format("could not be started ('{}' not found; install COLMAP 3.8, e.g. apt-get install colmap)",
                          options_.binary);
  } else if (WIFEXITED(status) && WEXITSTATUS(status) != 0) {
    failure = fmt::format("exited with status {}", WEXITSTATUS(status));
    // A COLMAP abort (glog CHECK) is reported by the shell as 128 + SIGABRT.
    if (WEXITSTATUS(status) == 134) failure += " (aborted)";
  }
  if (failure.empty()) return;
  throw InputError(log.string(), 0,
                   fmt::format("COLMAP {} {}; last lines of its log:{}", command, failure,
                               LogTail(log, options_.log_tail_lines)));
}

void ColmapDriver::CreateDatabase(const fs::path& database, const std::vector<ColmapDatabaseCamera>& cameras,
                                  const std::vector<ColmapDatabaseImage>& images) const {
  std::error_code ec;
  fs::remove(database, ec);
  // COLMAP creates its own schema, so the tables match the version that reads them.
  Run("database_creator", {{"database_path", database.string()}});
  try {
    SQLite::Database db(database.string(), SQLite::OPEN_READWRITE);
    SQLite::Transaction transaction(db);
    SQLite::Statement cam_stmt(db,
                               "INSERT INTO cameras(camera_id, model, width, height, params, prior_focal_length) "
                               "VALUES(?, ?, ?, ?, ?, 1)");
    for (const ColmapDatabaseCamera& c : cameras) {
      const std::vector<double> params = ColmapParamsFromCamera(c.camera);
      cam_stmt.bind(1, static_cast<int64_t>(c.camera_id));
      cam_stmt.bind(2, ColmapModelId(c.camera.model));
      cam_stmt.bind(3, c.camera.width);
      cam_stmt.bind(4, c.camera.height);
      cam_stmt.bind(5, params.data(), static_cast<int>(params.size() * sizeof(double)));
      cam_stmt.exec();
      cam_stmt.reset();
    }
    SQLite::Statement img_stmt(db, "INSERT INTO images(image_id, name, camera_id) VALUES(?, ?, ?)");
    SQLite::Statement kp_stmt(db, "INSERT INTO keypoints(image_id, rows, cols, data) VALUES(?, ?, 6, ?)");
    SQLite::Statement desc_stmt(db, "INSERT INTO descriptors(image_id, rows, cols, data) VALUES(?, ?, 128, ?)");
    for (const ColmapDatabaseImage& im : images) {
      img_stmt.bind(1, static_cast<int64_t>(im.image_id));
      img_stmt.bind(2, im.name);
      img_stmt.bind(3, static_cast<int64_t>(im.camera_id));
      img_stmt.exec();
      img_stmt.reset();
      // COLMAP's 6-column keypoints: x, y and the affine shape a11 a12 a21 a22 =
      // scale * rotation(angle), as its SIFT writes them.
      std::vector<float> kp(im.keypoints.size() * 6);
      for (size_t i = 0; i < im.keypoints.size(); ++i) {
        const cv::KeyPoint& k = im.keypoints[i];
        const Eigen::Vector2d p = ColmapPixelFromDnd(Eigen::Vector2d(k.pt.x, k.pt.y));
        const double scale = std::max(1e-3, k.size / 2.0);
        const double a = -k.angle * M_PI / 180.0;  // OpenCV angles are clockwise in image coordinates
        kp[6 * i + 0] = static_cast<float>(p.x());
        kp[6 * i + 1] = static_cast<float>(p.y());
        kp[6 * i + 2] = static_cast<float>(scale * std::cos(a));
        kp[6 * i + 3] = static_cast<float>(-scale * std::sin(a));
        kp[6 * i + 4] = static_cast<float>(scale * std::sin(a));
        kp[6 * i + 5] = static_cast<float>(scale * std::cos(a));
      }
      kp_stmt.bind(1, static_cast<int64_t>(im.image_id));
      kp_stmt.bind(2, static_cast<int64_t>(im.keypoints.size()));
      kp_stmt.bind(3, kp.data(), static_cast<int>(kp.size() * sizeof(float)));
      kp_stmt.exec();
      kp_stmt.reset();
      if (!im.descriptors.empty() &&
          (im.descriptors.type() != CV_8U || im.descriptors.cols != 128 ||
           im.descriptors.rows != static_cast<int>(im.keypoints.size())))
        throw InternalError("COLMAP database: descriptors of " + im.name + " must be N x 128 CV_8U");
      const cv::Mat desc = im.descriptors.isContinuous() ? im.descriptors : im.descriptors.clone();
      desc_stmt.bind(1, static_cast<int64_t>(im.image_id));
      desc_stmt.bind(2, static_cast<int64_t>(desc.rows));
      desc_stmt.bind(3, desc.data, static_cast<int>(desc.total()));
      desc_stmt.exec();
      desc_stmt.reset();
    }
    transaction.commit();
  } catch (const SQLite::Exception& e) {
    throw InputError(database.string(), 0, std::string("cannot write the COLMAP database: ") + e.what());
  }
}

std::map<std::string, uint32_t> ReadColmapImageIds(const fs::path& database) {
  std::map<std::string, uint32_t> ids;
  try {
    SQLite::Database db(database.string(), SQLite::OPEN_READONLY);
    SQLite::Statement query(db, "SELECT image_id, name FROM images");
    while (query.executeStep())
      ids[query.getColumn(1).getString()] = static_cast<uint32_t>(query.getColumn(0).getInt64());
  } catch (const SQLite::Exception& e) {
    throw InputError(database.string(), 0, std::string("cannot read the COLMAP database's images: ") + e.what());
  }
  return ids;
}

std::pair<uint32_t, uint32_t> ColmapImageIdsFromPairId(uint64_t pair_id) {
  constexpr uint64_t kMaxNumImages = 2147483647;  // COLMAP's Database::kMaxNumImages
  const uint64_t second = pair_id % kMaxNumImages;
  return {static_cast<uint32_t>((pair_id - second) / kMaxNumImages), static_cast<uint32_t>(second)};
}

std::vector<ColmapPair> ReadColmapPairs(const fs::path& database) {
  std::vector<ColmapPair> pairs;
  try {
    SQLite::Database db(database.string(), SQLite::OPEN_READONLY);
    SQLite::Statement query(db, "SELECT pair_id, rows FROM two_view_geometries");
    while (query.executeStep()) {
      const auto [a, b] = ColmapImageIdsFromPairId(static_cast<uint64_t>(query.getColumn(0).getInt64()));
      pairs.push_back({a, b, query.getColumn(1).getInt()});
    }
  } catch (const SQLite::Exception& e) {
    throw InputError(database.string(), 0, std::string("cannot read the COLMAP database's pairs: ") + e.what());
  }
  return pairs;
}

void WriteColmapPairs(const fs::path& path, const std::vector<std::string>& names,
                      const std::vector<std::pair<int, int>>& pairs) {
  std::ostringstream out;
  for (const auto& [a, b] : pairs) out << names.at(a) << " " << names.at(b) << "\n";
  WriteTextFile(path, out.str());
}

}  // namespace dnd
