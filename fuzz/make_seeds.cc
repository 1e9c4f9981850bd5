// Writes the seed corpora of fuzz/corpus/<target>/ (a few KB each) from small
// synthetic inputs built with dnd's own writers, so that the seeds are valid and the
// fuzzer starts from the formats' real structure:
//   build/fuzz/dnd_fuzz_seeds fuzz/corpus
// Deterministic: the same bytes on every run.
#include <cstdio>
#include <fstream>
#include <random>

#include <opencv2/imgcodecs.hpp>

#include "core/camera.h"
#include "core/fs.h"
#include "datasets/colmap_model.h"
#include "datasets/kapture.h"
#include "fuzz/fuzz_entries.h"
#include "mapping/map_bundle.h"

namespace dnd {
namespace {

std::map<std::string, std::string> ReadTree(const fs::path& root) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(root))
    if (e.is_regular_file()) files[fs::relative(e.path(), root).generic_string()] = ReadTextFile(e.path());
  return files;
}

void Write(const fs::path& file, const std::string& bytes) {
  fs::create_directories(file.parent_path());
  std::ofstream(file, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  std::printf("%s: %zu bytes\n", file.c_str(), bytes.size());
}

Rigid3d Pose(double x) {
  Rigid3d p;
  p.translation = Eigen::Vector3d(x, 0.1, -0.2);
  return p;
}

int Main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: dnd_fuzz_seeds OUT_DIR (fuzz/corpus)\n");
    return 2;
  }
  const fs::path out = argv[1];
  const fs::path tmp = fs::temp_directory_path() / "dnd_fuzz_seeds";
  fs::remove_all(tmp);
  const Camera pinhole = Camera::Pinhole(64, 48, 50, 50, 31.5, 23.5);

  // kapture: two cameras (one with a depth sensor), a rig, three records.
  {
    Kapture k;
    k.sensors["cam0"] = {"cam0", "front", "camera", pinhole};
    k.sensors["cam0_depth"] = {"cam0_depth", "front depth", "depth", pinhole};
    k.trajectories[{0, "cam0"}] = Pose(0);
    k.trajectories[{1, "cam0"}] = Pose(1);
    k.records_camera = {{0, "cam0", "cam0/000.png"}, {1, "cam0", "cam0/001.png"}};
    k.records_depth = {{0, "cam0_depth", "cam0/000.depth"}};
    WriteKapture(tmp / "kapture", k);
    auto files = ReadTree(tmp / "kapture");
    Write(out / "kapture" / "seed_full", fuzz::Pack(files));
    files.erase("sensors/records_depth.txt");
    files.erase("sensors/trajectories.txt");
    Write(out / "kapture" / "seed_query", fuzz::Pack(files));
  }
  // COLMAP: the same two images and three points, text and binary.
  {
    ColmapModel m;
    m.cameras[1] = {1, pinhole};
    for (uint32_t id = 1; id <= 2; ++id) {
      ColmapImage im;
      im.image_id = id;
      im.camera_id = 1;
      im.name = "cam0/00" + std::to_string(id) + ".png";
      im.cam_from_world = Pose(id);
      im.points2D = {{10, 10}, {20, 30}, {40, 5}};
      im.point3D_ids = {1, 2, kColmapInvalidPoint3DId};
      m.images[id] = im;
    }
    for (uint64_t id = 1; id <= 2; ++id) {
      ColmapPoint3D p;
      p.point3D_id = id;
      p.point_in_world = Eigen::Vector3d(0.5 * id, 1, 3);
      p.error = 0.4;
      p.track = {{1, static_cast<uint32_t>(id - 1)}, {2, static_cast<uint32_t>(id - 1)}};
      m.points3D[id] = p;
    }
    WriteColmapModel(tmp / "colmap_text", m, ColmapFormat::kText);
    WriteColmapModel(tmp / "colmap_bin", m, ColmapFormat::kBinary);
    Write(out / "colmap" / "seed_text", fuzz::Pack(ReadTree(tmp / "colmap_text")));
    Write(out / "colmap" / "seed_binary", fuzz::Pack(ReadTree(tmp / "colmap_bin")));
  }
  // A map bundle: one camera, two images with 4 keypoints each, three points.
  {
    MapBundle b;
    b.cameras["cam0"] = pinhole;
    for (int i = 0; i < 3; ++i) {
      MapPoint p;
      p.point_in_world = Eigen::Vector3f(0.3f * i, 0.5f, 3.f);
      p.track_length = 2;
      b.points.push_back(p);
    }
    std::mt19937 rng(1);
    for (int i = 0; i < 2; ++i) {
      MapImage im;
      im.name = "cam0/00" + std::to_string(i) + ".png";
      im.camera_id = "cam0";
      im.cam_from_world = Pose(i);
      im.descriptors = cv::Mat(4, 128, CV_8U);
      for (int r = 0; r < 4; ++r) {
        im.keypoints.emplace_back(cv::Point2f(10.f + 10 * r, 20.f), 2.f);
        for (int c = 0; c < 128; ++c) im.descriptors.at<uint8_t>(r, c) = static_cast<uint8_t>(rng() % 256);
      }
      im.point_ids = {0, 1, 2, -1};
      b.images.push_back(im);
    }
    b.info = {{"source", "fuzz seed"}};
    b.Save(tmp / "bundle");
    Write(out / "map_bundle" / "seed_small", fuzz::Pack(ReadTree(tmp / "bundle")));
  }
  // Images: small PNG (colour, grey, 16-bit) and JPEG.
  {
    cv::Mat bgr(12, 16, CV_8UC3), grey(12, 16, CV_8UC1), deep(12, 16, CV_16UC1);
    cv::randu(bgr, 0, 255);
    cv::randu(grey, 0, 255);
    cv::randu(deep, 0, 65535);
    std::vector<unsigned char> bytes;
    auto put = [&](const cv::Mat& m, const std::string& ext, const std::string& name) {
      cv::imencode(ext, m, bytes);
      Write(out / "image" / name, std::string(bytes.begin(), bytes.end()));
    };
    put(bgr, ".png", "seed_bgr.png");
    put(grey, ".png", "seed_grey.png");
    put(deep, ".png", "seed_16bit.png");
    put(bgr, ".jpg", "seed_bgr.jpg");
    put(grey, ".jpg", "seed_grey.jpg");
    // The PNG fast path's target starts from the same PNGs (its seed_filters_* files,
    // every filter type over two IDAT chunks, are kept in the repository as written).
    fs::create_directories(out / "png");
    for (const char* name : {"seed_bgr.png", "seed_grey.png", "seed_16bit.png"})
      fs::copy_file(out / "image" / name, out / "png" / name, fs::copy_options::overwrite_existing);
  }
  // HTTP requests: health, a valid query, a few malformed ones.
  {
    cv::Mat image(48, 64, CV_8UC3, cv::Scalar(40, 90, 160));
    std::vector<unsigned char> png;
    cv::imencode(".png", image, png);
    const std::string body(png.begin(), png.end());
    Write(out / "http_request" / "seed_health", "GET /v1/health HTTP/1.1\r\nHost: x\r\n\r\n");
    Write(out / "http_request" / "seed_query",
          "POST /v1/query?camera=cam0&depth=1 HTTP/1.1\r\nHost: x\r\nContent-Type: image/png\r\nContent-Length: " +
              std::to_string(body.size()) + "\r\n\r\n" + body);
    Write(out / "http_request" / "seed_unknown_camera",
          "POST /v1/query?camera=%ff HTTP/1.1\r\nHost: x\r\nContent-Length: 3\r\n\r\nabc");
    Write(out / "http_request" / "seed_chunked",
          "POST /v1/query?camera=cam0 HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n3\r\nabc\r\n0\r\n\r\n");
    Write(out / "http_request" / "seed_range",
          "GET /v1/health HTTP/1.1\r\nHost: x\r\nRange: bytes=0-3,5-\r\nConnection: close\r\n\r\n");
  }
  fs::remove_all(tmp);
  return 0;
}

}  // namespace
}  // namespace dnd

int main(int argc, char** argv) { return dnd::Main(argc, argv); }
