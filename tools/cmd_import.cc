// dnd import tum | colmap: convert recordings into the dnd dataset layout
// (DESIGN.md §4), atomically.
#include <iostream>
#include <memory>

#include <fmt/format.h>

#include "core/error.h"
#include "core/fs.h"
#include "core/progress.h"
#include "datasets/colmap_model.h"
#include "datasets/kapture.h"
#include "datasets/tum_import.h"
#include "tools/commands.h"

namespace dnd {
namespace {

struct TumFlags {
  std::string in, out, camera, masks;
  int query_every = 0;
  double max_association_s = 0.02;
  double image_delay_s = 0.0;
  bool align_depth = false;
  int threads = 0;
};

struct ColmapFlags {
  std::string model, images, out;
  int threads = 0;
};

void RunImportTum(const TumFlags& flags) {
  ApplyThreads(flags.threads);
  TumImportOptions options;
  options.camera_file = flags.camera;
  options.query_every = flags.query_every;
  options.masks_dir = flags.masks;
  options.max_association_s = flags.max_association_s;
  options.image_delay_s = flags.image_delay_s;
  options.align_depth = flags.align_depth;
  std::string why;
  if (!options.Check(&why)) throw InputError(why);
  const TumImportReport report = ImportTum(flags.in, flags.out, options);
  std::cout << "dnd import tum: " << report.Summary() << "\n"
            << "wrote " << flags.out << "/{mapping,query,query_gt}\n";
}

// COLMAP model + image folder -> OUT/mapping (kapture with poses and images).
void RunImportColmap(const ColmapFlags& flags) {
  ApplyThreads(flags.threads);
  if (!fs::is_directory(flags.images)) throw InputError(flags.images, 0, "image folder not found");
  const ColmapModel model = ReadColmapModel(flags.model);
  if (model.images.empty()) throw InputError(flags.model, 0, "the COLMAP model has no images");
  const Kapture kapture = KaptureFromColmapModel(model);
  for (const auto& r : kapture.records_camera) {
    const fs::path src = fs::path(flags.images) / r.path;
    if (!fs::is_regular_file(src)) throw InputError(src.string(), 0, "image named in the COLMAP model is missing");
  }
  StagingDir staging(flags.out);
  const fs::path mapping = staging.path() / "mapping";
  ProgressBar progress("import colmap", kapture.records_camera.size());
  for (const auto& r : kapture.records_camera) {
    const fs::path dst = RecordPath(mapping, r);
    fs::create_directories(dst.parent_path());
    fs::copy_file(fs::path(flags.images) / r.path, dst, fs::copy_options::overwrite_existing);
    progress.Tick();
  }
  progress.Finish();
  WriteKapture(mapping, kapture);
  staging.Commit();
  std::cout << fmt::format("dnd import colmap: {} images, {} cameras -> {}/mapping ({} 3D points not carried)\n",
                           kapture.records_camera.size(), model.cameras.size(), flags.out, model.points3D.size());
}

}  // namespace

void AddImportCommand(CLI::App& app) {
  CLI::App* import = app.add_subcommand(
      "import",
      "Convert TUM RGB-D or COLMAP data into the dnd dataset layout (kapture):\n"
      "OUT/mapping (images, poses, depth), OUT/query (images + sensors only), OUT/query_gt\n"
      "(the queries' poses and depth). See 'dnd import tum --help', 'dnd import colmap --help'.");
  import->require_subcommand(1);

  auto t = std::make_shared<TumFlags>();
  CLI::App* tum = import->add_subcommand(
      "tum",
      "Import a TUM RGB-D sequence (rgb, depth, groundtruth, camera.txt) as mapping/query/query_gt");
  tum->footer(
      "Import a TUM RGB-D sequence folder: rgb.txt, depth.txt, groundtruth.txt, camera.txt and\n"
      "optionally associations.txt ('t_rgb rgb t_depth depth'; without it RGB and depth are paired\n"
      "by nearest timestamp within --max-difference, as TUM's associate.py does). The\n"
      "groundtruth (camera->world, qw last) is interpolated (slerp + linear centre) to each RGB\n"
      "timestamp and stored as world->camera; frames outside the groundtruth are dropped.\n"
      "camera.txt (or --camera) holds one COLMAP model line, e.g.\n"
      "'FULL_OPENCV 640 480 fx fy cx cy k1 k2 p1 p2 k3 k4 k5 k6', taken in OpenCV pixel convention.\n"
      "Depth PNGs become float32 metres (value / 5000; 0 stays invalid). Kapture timestamps are\n"
      "the RGB timestamps in microseconds; sensors cam0 (colour) and cam0_depth (registered depth).\n"
      "With --query-every N, frame i is a query when i % N == N / 2 (N = 5: frames 2, 7, 12, ...),\n"
      "so every query has mapping frames on both sides; queries' poses and depth go to\n"
      "OUT/query_gt only; --query-every 1 makes every frame a query (a query recording whose map\n"
      "comes from another import). --masks DIR brings person masks (DIR/<rgb path as .png>,\n"
      "16-bit instances) into OUT/query_gt/masks/ (queries: the F metrics) or OUT/mapping/masks/.\n"
      "OUT is written atomically (replaced if it exists).\n"
      "Example: dnd import tum --in ../shared/data/tum_fr1_rpy_dev --out DATA --query-every 5\n"
      "         dnd import tum --in ../shared/data/bonn_crowd_dev/map --out BONN_MAP\n"
      "         dnd import tum --in ../shared/data/bonn_crowd_dev/query --out BONN_QUERY --query-every 1 \\\n"
      "             --masks ../shared/data/bonn_crowd_dev/query/masks");
  tum->add_option("--in", t->in, "TUM sequence folder")->required();
  tum->add_option("--out", t->out, "Output dataset folder")->required();
  tum->add_option("--camera", t->camera, "Camera file (one COLMAP model line); default IN/camera.txt");
  tum->add_option("--query-every", t->query_every, "Send every Nth frame to the query side (0 = none, 1 = all)")
      ->capture_default_str();
  tum->add_option("--masks", t->masks, "Folder of per-frame person masks (<rgb path>.png, 16-bit instances)");
  tum->add_option("--max-difference", t->max_association_s,
                  "Largest RGB-depth time difference when pairing without associations.txt, seconds")
      ->capture_default_str();
  tum->add_option("--image-delay", t->image_delay_s,
                  "Seconds a frame's timestamp trails its image: poses are the groundtruth at t - DELAY\n"
                  "(TUM fr1/rpy: 0.02; see docs/localize.md)")
      ->capture_default_str();
  tum->add_flag("--align-depth", t->align_depth,
                "Warp each depth frame to its RGB frame's instant with the groundtruth poses");
  tum->add_option("--threads", t->threads, "Threads (0 = all cores)")->capture_default_str();
  tum->callback([t] { RunImportTum(*t); });

  auto c = std::make_shared<ColmapFlags>();
  CLI::App* colmap = import->add_subcommand(
      "colmap",
      "Import a COLMAP sparse model and its images as OUT/mapping");
  colmap->footer(
      "Import a COLMAP sparse model (cameras/images/points3D, .bin or .txt) and its image folder\n"
      "as OUT/mapping: one camera sensor 'cam<camera_id>' per COLMAP camera, the images'\n"
      "poses as trajectories (timestamp = image id), images copied. Principal points are\n"
      "shifted by -0.5 px into dnd's OpenCV convention. No depth, no query split.\n"
      "Example: dnd import colmap --model sparse/0 --images images --out DATA");
  colmap->add_option("--model", c->model, "COLMAP model folder (cameras, images, points3D)")->required();
  colmap->add_option("--images", c->images, "Folder the COLMAP image names are relative to")->required();
  colmap->add_option("--out", c->out, "Output dataset folder")->required();
  colmap->add_option("--threads", c->threads, "Threads (0 = all cores)")->capture_default_str();
  colmap->callback([c] { RunImportColmap(*c); });
}

}  // namespace dnd
