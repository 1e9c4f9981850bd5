#include "tools/demo.h"

#include <algorithm>
#include <functional>
#include <iostream>
#include <map>
#include <memory>

#include <fmt/format.h>

#include "core/depth_io.h"
#include "core/error.h"
#include "core/progress.h"
#include "core/timer.h"
#include "datasets/kapture.h"
#include "datasets/synth_venue.h"
#include "depth/depth_pipeline.h"
#include "depth/people/person_segmenter.h"
#include "query/eval_depth.h"
#include "query/eval_pose.h"
#include "query/query_output.h"
#include "query/query_pipeline.h"
#include "tools/map_cli.h"
#include "tools/report/figures.h"
#include "tools/report/html_report.h"
#include "tools/report/map_picture.h"
#include "tools/report/svg_plot.h"

namespace dnd {
namespace {

// Runs a batch stage in process; a failure is the demo's problem, not its end.
std::string RunStage(const std::string& stage, const std::function<void()>& run) {
  try {
    run();
    return "";
  } catch (const std::exception& e) {
    return stage + " failed: " + e.what();
  }
}

double Percentile(const cv::Mat& depth, double q) {
  std::vector<float> v;
  for (int i = 0; i < depth.rows * depth.cols; ++i) {
    const float d = depth.at<float>(i);
    if (d > 0 && std::isfinite(d)) v.push_back(d);
  }
  if (v.empty()) return 10.0;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1)));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

struct MethodRun {
  std::string name;
  std::unique_ptr<DepthPipeline> depth;  // baselines; null for the network rows
  std::unique_ptr<DepthEvaluator> evaluator;
  std::unique_ptr<AbsRelByDepth> by_depth;
  double ms = 0;
  int frames = 0;
  std::string note;
};


// What the steps of one demo run share; each step reads what the earlier ones left.
struct DemoRun {
  const DemoOptions& o;
  DemoResult result;
  ReportData report;
  fs::path dataset;
  fs::path map_dir;
  std::shared_ptr<const MapBundle> map;
  // The map prepared for reprojection once, for the pipeline and the baselines.
  std::shared_ptr<const MapReprojector> reprojector;
  std::unique_ptr<QueryPipeline> pipeline;
  bool have_network = false;
  Kapture query, gt;
  std::vector<MethodRun> methods;
  std::vector<ReportMethod> not_run;
  Trajectories estimate;
  std::unique_ptr<StagingDir> pred_staging;
  std::unique_ptr<PredictionWriter> pred_writer;
  std::vector<int> prior_points;  // per query frame; -1 where unregistered or failed
  double localize_ms = 0;
  int registered = 0;

  explicit DemoRun(const DemoOptions& options) : o(options) {}
  void Problem(const std::string& p) {
    std::cerr << "dnd demo: " << p << "\n";
    result.problems.push_back(p);
  }
};

// Returns whether there is a dataset to go on with.
bool PrepareDataset(DemoRun& run) {
  const DemoOptions& o = run.o;
  bool have_dataset = true;
  if (o.input.empty()) {
    run.report.reproduce += fmt::format("dnd synth --preset {} --seed {} --out {}\n", o.preset, o.seed, run.dataset.string());
    Timer t;
    const std::string failure = RunStage("the synthetic venue (dnd synth)", [&] {
      SynthOptions synth;
      synth.preset = SynthPresetFromString(o.preset);
      synth.seed = o.seed;
      std::string why;
      if (!synth.Resolved().Check(&why)) throw InputError("--preset " + o.preset + ": " + why);
      std::cout << GenerateSyntheticVenue(synth, run.dataset).OneLine() << std::endl;
    });
    run.report.stage_times.push_back({"synthetic venue (dnd synth)", t.ElapsedMs() / 1000, 0, o.preset});
    if (!failure.empty()) {
      run.Problem(failure);
      have_dataset = false;
    }
  } else {
    if (!fs::is_directory(run.dataset / "query"))
      throw InputError(run.dataset.string(), 0, "not a dataset folder (no query/ inside)");
  }
  run.report.facts.push_back({"dataset", run.dataset.string() + (o.input.empty() ? fmt::format(" (synthetic, preset {}, seed {})", o.preset, o.seed) : "")});
  return have_dataset;
}

// As `dnd map` builds it with its default flags.
void BuildMap(DemoRun& run) {
  // With depth records (the synthetic venue, RGB-D imports) the fused dense cloud
  // covers untextured surfaces too, so far points no longer show through them in
  // the prior (tiny seed 7, GT poses and masks: prior AbsRel 0.42 sparse, 0.021 dense).
  MapFlags flags;
  flags.input = (run.dataset / "mapping").string();
  flags.out = run.map_dir.string();
  flags.threads = run.o.threads;
  flags.dense = fs::exists(run.dataset / "mapping" / "sensors" / "records_depth.txt");
  run.report.reproduce += fmt::format("dnd map --input {} --out {}{}\n", flags.input, flags.out, flags.dense ? " --dense" : "");
  Timer t;
  const std::string failure = RunStage("mapping (dnd map)", [&] {
    const VenueTrainingOptions venue = VenueTrainingOptionsFrom(flags);
    const MapBuildReport built = BuildAndSaveMap(flags, MapBuildOptionsFrom(flags), run.map_dir, &venue, nlohmann::json());
    std::cout << "dnd map: " << built.Summary() << "wrote " << flags.out << std::endl;
  });
  run.report.stage_times.push_back({"map (dnd map)", t.ElapsedMs() / 1000, 0, ""});
  if (!failure.empty()) run.Problem(failure);
}

void LoadMap(DemoRun& run) {
  try {
    Timer t;
    run.map = std::make_shared<const MapBundle>(MapBundle::Load(run.map_dir));
    run.report.stage_times.push_back({"load map", t.ElapsedMs() / 1000, 0, run.map_dir.string()});
  } catch (const std::exception& e) {
    run.Problem(std::string("the map could not be loaded: ") + e.what());
    return;
  }
  const MapBundle& map = *run.map;
  run.report.facts.push_back({"map", fmt::format("{} ({} points, {} dense points, {} images, source {})", run.map_dir.string(),
                                                 map.points.size(), map.dense.size(), map.images.size(),
                                                 map.info.value("source", std::string("?")))});
  MapPictureOptions picture;
  run.report.map_pictures.push_back({"map points coloured by height (white dots: mapping cameras)", RenderMapPicture(map, picture)});
  picture.color_by_height = false;
  picture.elevation_deg = 80;
  run.report.map_pictures.push_back({"map points in their colours, seen from above", RenderMapPicture(map, picture)});
}

// Reads the query frames and starts the product pipeline; without the network
// the localisation still runs (the baselines need its poses).
void StartPipeline(DemoRun& run) {
  try {
    run.query = ReadKapture(run.dataset / "query");
    run.gt = ReadKapture(run.dataset / "query_gt");
  } catch (const std::exception& e) {
    run.Problem(std::string("the query frames could not be read: ") + e.what());
  }
  QueryPipelineOptions options;
  // The map's own models (dnd map trains them on the venue), as dnd query takes them.
  options.depth.completion.model_path = run.o.model.empty() ? VenueModelPath(run.map_dir) : run.o.model;
  options.depth.segmenter.model_path = VenueSegmenterPath(run.map_dir);
  options.depth.completion.threads = run.o.threads;
  try {
    run.reprojector = std::make_shared<const MapReprojector>(*run.map);
    run.pipeline = QueryPipeline::Create(run.map, run.reprojector, options);
  } catch (const std::exception& e) {
    run.Problem(std::string("the network completion could not start (rows 'network' not run): ") + e.what());
    options.depth.completion.method = CompletionMethod::kPrior;
    try {
      if (!run.reprojector) run.reprojector = std::make_shared<const MapReprojector>(*run.map);
      run.pipeline = QueryPipeline::Create(run.map, run.reprojector, options);
    } catch (const std::exception& e2) {
      run.Problem(std::string("localisation could not start: ") + e2.what());
    }
  }
}

MethodRun* AddMethod(DemoRun& run, const std::string& name, const std::string& note) {
  MethodRun m;
  m.name = name;
  m.note = note;
  DepthEvalOptions eval;
  eval.max_depth = run.o.max_depth;
  m.evaluator = std::make_unique<DepthEvaluator>(eval);
  m.by_depth = std::make_unique<AbsRelByDepth>(0.1, run.o.max_depth, 0.5);
  run.methods.push_back(std::move(m));
  return &run.methods.back();
}

// The network rows and the baselines, and the network's predictions written as
// `dnd query` would write them.
void StartMethods(DemoRun& run) {
  run.have_network = run.pipeline && run.pipeline->Describe().value("method", "") == "network";
  if (!run.pipeline) return;
  if (run.have_network) {
    AddMethod(run, "network", "the shipped model at the estimated pose (the product path)");
    AddMethod(run, "network @ GT pose", "the same at the GT pose: the localisation's share of the error");
  } else {
    run.not_run.push_back({"network", nullptr, "the model could not be loaded"});
  }
  for (const auto& name : run.o.baselines) {
    DepthPipelineOptions d;
    try {
      d.completion.method = CompletionMethodFromString(name);
      d.completion.threads = run.o.threads;
      auto depth = std::make_unique<DepthPipeline>(run.reprojector, d);
      AddMethod(run, name, "")->depth = std::move(depth);
    } catch (const std::exception& e) {
      run.Problem("baseline " + name + " could not start: " + e.what());
      run.not_run.push_back({name, nullptr, e.what()});
    }
  }
  if (run.have_network) {
    run.pred_staging = std::make_unique<StagingDir>(run.o.out / "pred_network");
    run.pred_writer = std::make_unique<PredictionWriter>(run.pred_staging->path(), run.query);
  }
}

// The query frames shown as picture strips: evenly spread, first and last included.
std::vector<size_t> ShownFrames(int report_frames, size_t n) {
  std::vector<size_t> shown;
  for (int k = 0; k < report_frames && n > 0; ++k) {
    const size_t i = report_frames == 1 ? 0 : k * (n - 1) / (report_frames - 1);
    if (shown.empty() || shown.back() != i) shown.push_back(i);
  }
  return shown;
}

// One query frame with what its evaluation needs from the ground truth.
struct DemoFrame {
  const KaptureRecord& record;
  Camera camera;
  cv::Mat image;
  cv::Mat gt_depth;
  cv::Mat mask;
  std::optional<Rigid3d> gt_pose;
};

DemoFrame ReadFrame(const DemoRun& run, const KaptureRecord& record) {
  const fs::path query_dir = run.dataset / "query";
  const fs::path gt_dir = run.dataset / "query_gt";
  DemoFrame f{record, run.query.Sensor(record.sensor_id).camera, cv::Mat(), cv::Mat(), cv::Mat(), std::nullopt};
  f.image = ReadImage(RecordPath(query_dir, record).string());
  const KaptureRecord* depth_record = run.gt.DepthRecordFor(record);
  if (!depth_record) throw InputError(gt_dir.string(), 0, "no GT depth for " + record.path);
  Camera depth_camera = run.gt.sensors.count(depth_record->sensor_id) ? run.gt.Sensor(depth_record->sensor_id).camera : f.camera;
  if (depth_camera.width <= 0) depth_camera = f.camera;
  f.gt_depth = ReadKaptureDepth(RecordPath(gt_dir, *depth_record).string(), depth_camera.width, depth_camera.height);
  f.mask = ReadMaskIfPresent(gt_dir, record.path);
  f.gt_pose = run.gt.CamFromWorld(record);
  return f;
}

// Every method's prediction for the frame, each evaluated and timed; keyed by method name.
std::map<std::string, cv::Mat> PredictAndEvaluate(DemoRun& run, const DemoFrame& f, const QueryResult& q) {
  std::map<std::string, cv::Mat> predictions;
  for (auto& m : run.methods) {
    cv::Mat pred;
    if (m.name == "network") {
      pred = q.depth;
      if (q.registered()) m.ms += q.timing_ms.at("reproject") + q.timing_ms.at("occluders") + q.timing_ms.at("complete");
    } else if (m.name == "network @ GT pose") {
      if (f.gt_pose) {
        const QueryResult at_gt = run.pipeline->DepthAtPose(f.image, f.camera, *f.gt_pose, cv::Mat());
        pred = at_gt.depth;
        m.ms += at_gt.timing_ms.at("total");
      }
    } else if (q.registered()) {
      Timer t;
      pred = m.depth->Run(f.image, f.camera, q.localization.cam_from_world).depth;
      m.ms += t.ElapsedMs();
    }
    if (!pred.empty()) ++m.frames;
    m.evaluator->AddFrame(f.record.path, f.gt_depth, pred, f.mask);
    m.by_depth->Add(f.gt_depth, pred);
    predictions[m.name] = pred;
  }
  return predictions;
}

ReportFrame MakeReportFrame(const DemoRun& run, const DemoFrame& f, const QueryResult& q,
                            const std::map<std::string, cv::Mat>& predictions) {
  const double hi = Percentile(f.gt_depth, 0.98) * 1.1;
  const std::string shown_method = run.have_network ? "network" : (run.methods.empty() ? "" : run.methods[0].name);
  const cv::Mat pred = predictions.count(shown_method) ? predictions.at(shown_method) : cv::Mat();
  ReportFrame frame;
  frame.name = f.record.path;
  frame.caption = q.registered()
      ? fmt::format("registered: {} inliers; {} prior points, {} prior pixels removed as occluders{}",
                    q.localization.num_inliers, q.prior_points, q.removed_pixels,
                    f.gt_pose ? fmt::format("; pose error {:.3f} m, {:.2f} deg",
                                            CenterErrorM(q.localization.cam_from_world, *f.gt_pose),
                                            RotationErrorDeg(q.localization.cam_from_world, *f.gt_pose))
                              : "")
      : "not registered: " + q.localization.reason;
  frame.panels.push_back({"query", CaptionedPanel(f.image, "query")});
  frame.panels.push_back({"prior", CaptionedPanel(DepthPreview(q.prior, 0, hi), "sparse prior")});
  frame.panels.push_back({shown_method, CaptionedPanel(DepthPreview(pred, 0, hi), "prediction: " + shown_method)});
  frame.panels.push_back({"GT", CaptionedPanel(DepthPreview(f.gt_depth, 0, hi), "GT depth")});
  frame.panels.push_back({"error", CaptionedPanel(ErrorMapPreview(pred, f.gt_depth, 0.5, f.mask), "AbsRel error (people outlined)")});
  return frame;
}

// Localise, complete with every method, evaluate; a failed frame is a problem, not the end.
void RunQueryFrames(DemoRun& run) {
  const size_t n = run.pipeline ? run.query.records_camera.size() : 0;
  const std::vector<size_t> shown = ShownFrames(run.o.report_frames, n);
  ProgressBar progress("demo: query frames", n);
  for (size_t i = 0; i < n; ++i) {
    const KaptureRecord& record = run.query.records_camera[i];
    try {
      const DemoFrame f = ReadFrame(run, record);
      const QueryResult q = run.pipeline->Query(f.image, f.camera, true);
      run.localize_ms += q.timing_ms.at("localize");
      if (q.registered()) {
        ++run.registered;
        run.estimate[{record.timestamp, record.sensor_id}] = q.localization.cam_from_world;
      }
      run.prior_points.push_back(q.registered() ? q.prior_points : -1);
      if (run.pred_writer)
        run.pred_writer->Add(record, q.depth,
                             q.registered() ? std::optional<Rigid3d>(q.localization.cam_from_world) : std::nullopt,
                             run.o.max_depth);
      const std::map<std::string, cv::Mat> predictions = PredictAndEvaluate(run, f, q);
      if (std::find(shown.begin(), shown.end(), i) != shown.end())
        run.report.frames.push_back(MakeReportFrame(run, f, q, predictions));
    } catch (const std::exception& e) {
      run.Problem("frame " + record.path + " failed: " + e.what());
      run.prior_points.push_back(-1);
    }
    progress.Tick();
  }
  progress.Finish();
  if (!run.pipeline) return;
  run.report.stage_times.push_back({"localise (per query)", run.localize_ms / 1000, static_cast<int>(n), "retrieval, matching, PnP, refinement"});
  for (const auto& m : run.methods)
    run.report.stage_times.push_back({"depth: " + m.name, m.ms / 1000, m.frames, "prior + occluder filter + completion"});
  run.report.facts.push_back({"query frames", fmt::format("{} ({} registered)", n, run.registered)});
  run.report.facts.push_back({"pipeline", run.pipeline->Describe().dump()});
}

void WriteEvaluation(DemoRun& run) {
  ReportData& report = run.report;
  nlohmann::json all_eval = nlohmann::json::object();
  std::vector<PlotSeries> depth_series, points_series;
  for (auto& m : run.methods) {
    const DepthEvalResult r = m.evaluator->Result();
    all_eval[m.name] = r.ToJson();
    report.methods.push_back({m.name, r.ToJson(), m.note});
    depth_series.push_back({m.name, m.by_depth->BinCenters(), m.by_depth->MeanAbsRel(), true});
    if (m.name == "network" || m.name == "ipbasic") {
      PlotSeries s{m.name, {}, {}, false};
      for (size_t i = 0; i < r.rows.size() && i < run.prior_points.size(); ++i) {
        if (!r.rows[i].has_prediction || run.prior_points[i] < 0 || r.rows[i].fb.pixels == 0) continue;
        s.x.push_back(run.prior_points[i]);
        s.y.push_back(r.rows[i].fb.abs_rel);
      }
      points_series.push_back(s);
    }
  }
  for (auto& m : run.not_run) report.methods.push_back(m);
  if (!run.methods.empty()) {
    PlotOptions p;
    p.title = "AbsRel vs GT depth (F+B)";
    p.x_label = "GT depth (m)";
    p.y_label = "mean AbsRel";
    report.plots_svg.push_back(RenderSvgPlot(depth_series, p));
    p.title = "AbsRel vs prior points per frame (F+B)";
    p.x_label = "map points in the prior";
    p.y_label = "frame AbsRel";
    report.plots_svg.push_back(RenderSvgPlot(points_series, p));
    WriteTextFile(run.o.out / "eval_depth.json", all_eval.dump(2) + "\n");
  }
  if (run.pipeline) {
    const PoseEvalResult pose = EvaluatePoses(run.gt, run.estimate);
    report.pose_eval = pose.ToJson();
    WriteTextFile(run.o.out / "eval_pose.json", report.pose_eval.dump(2) + "\n");
  }
}

// Commits pred_network/ only now, so a run that died midway leaves no half folder.
void FinishPredictions(DemoRun& run) {
  if (!run.pred_writer) return;
  run.pred_writer->Finish();
  run.pred_staging->Commit();
  run.report.reproduce += fmt::format(
      "dnd query --map {0} --input {1}/query --out {2}/pred_network\n"
      "dnd eval depth --gt {1}/query_gt --pred {2}/pred_network --json {2}/depth.json\n"
      "dnd eval pose --gt {1}/query_gt --est {2}/pred_network/sensors/trajectories.txt --json {2}/pose.json\n",
      run.map_dir.string(), run.dataset.string(), run.o.out.string());
}

}  // namespace

DemoResult RunDemo(const DemoOptions& o) {
  DemoRun run(o);
  run.report.title = "dnd demo: metric pose and dense depth in a crowded venue";
  fs::create_directories(o.out);
  run.dataset = o.input.empty() ? o.out / "dataset" : o.input;
  run.map_dir = o.map.empty() ? o.out / "map" : o.map;
  run.report.reproduce = fmt::format("dnd demo --out {}{}{} --threads {}\n# which runs:\n", o.out.string(),
                                     o.input.empty() ? "" : " --input " + o.input.string(),
                                     o.map.empty() ? "" : " --map " + o.map.string(), o.threads);
  const bool have_dataset = PrepareDataset(run);
  if (o.map.empty() && have_dataset) BuildMap(run);
  if (have_dataset) LoadMap(run);
  if (run.map) StartPipeline(run);
  StartMethods(run);
  RunQueryFrames(run);
  WriteEvaluation(run);
  FinishPredictions(run);
  run.report.summary =
      "A camera in a mapped venue gets its 6-DoF pose (retrieval, 2D-3D matching, PnP LO-RANSAC, "
      "refinement) and metric dense depth (the map reprojected at that pose as a sparse prior, "
      "occluded points removed, completed by the network), evaluated against ground truth next to "
      "classical completions measured in the same run.";
  run.report.problems = run.result.problems;
  run.result.report = o.out / "report.html";
  WriteHtmlReport(run.result.report, run.report);
  return run.result;
}

}  // namespace dnd
