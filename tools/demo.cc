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

}  // namespace

DemoResult RunDemo(const DemoOptions& o) {
  DemoResult result;
  ReportData report;
  report.title = "dnd demo: metric pose and dense depth in a crowded venue";
  auto problem = [&](const std::string& p) {
    std::cerr << "dnd demo: " << p << "\n";
    result.problems.push_back(p);
  };
  fs::create_directories(o.out);
  const fs::path dataset = o.input.empty() ? o.out / "dataset" : o.input;
  const fs::path map_dir = o.map.empty() ? o.out / "map" : o.map;
  std::string& reproduce = report.reproduce;
  reproduce = fmt::format("dnd demo --out {}{}{} --threads {}\n# which runs:\n", o.out.string(),
                          o.input.empty() ? "" : " --input " + o.input.string(),
                          o.map.empty() ? "" : " --map " + o.map.string(), o.threads);

  // 1. Dataset.
  bool have_dataset = true;
  if (o.input.empty()) {
    reproduce += fmt::format("dnd synth --preset {} --seed {} --out {}\n", o.preset, o.seed, dataset.string());
    Timer t;
    const std::string failure = RunStage("the synthetic venue (dnd synth)", [&] {
      SynthOptions synth;
      synth.preset = SynthPresetFromString(o.preset);
      synth.seed = o.seed;
      std::string why;
      if (!synth.Resolved().Check(&why)) throw InputError("--preset " + o.preset + ": " + why);
      std::cout << GenerateSyntheticVenue(synth, dataset).OneLine() << std::endl;
    });
    report.stage_times.push_back({"synthetic venue (dnd synth)", t.ElapsedMs() / 1000, 0, o.preset});
    if (!failure.empty()) {
      problem(failure);
      have_dataset = false;
    }
  } else {
    if (!fs::is_directory(dataset / "query"))
      throw InputError(dataset.string(), 0, "not a dataset folder (no query/ inside)");
  }
  report.facts.push_back({"dataset", dataset.string() + (o.input.empty() ? fmt::format(" (synthetic, preset {}, seed {})", o.preset, o.seed) : "")});

  // 2. Map, as `dnd map` builds it with its default flags.
  if (o.map.empty() && have_dataset) {
    // With depth records (the synthetic venue, RGB-D imports) the fused dense cloud
    // covers untextured surfaces too, so far points no longer show through them in
    // the prior (tiny seed 7, GT poses and masks: prior AbsRel 0.42 sparse, 0.021 dense).
    MapFlags flags;
    flags.input = (dataset / "mapping").string();
    flags.out = map_dir.string();
    flags.threads = o.threads;
    flags.dense = fs::exists(dataset / "mapping" / "sensors" / "records_depth.txt");
    reproduce += fmt::format("dnd map --input {} --out {}{}\n", flags.input, flags.out, flags.dense ? " --dense" : "");
    Timer t;
    const std::string failure = RunStage("mapping (dnd map)", [&] {
      const VenueTrainingOptions venue = VenueTrainingOptionsFrom(flags);
      const MapBuildReport built = BuildAndSaveMap(flags, MapBuildOptionsFrom(flags), map_dir, &venue, nlohmann::json());
      std::cout << "dnd map: " << built.Summary() << "wrote " << flags.out << std::endl;
    });
    report.stage_times.push_back({"map (dnd map)", t.ElapsedMs() / 1000, 0, ""});
    if (!failure.empty()) problem(failure);
  }
  std::shared_ptr<const MapBundle> map;
  if (have_dataset) {
    try {
      Timer t;
      map = std::make_shared<const MapBundle>(MapBundle::Load(map_dir));
      report.stage_times.push_back({"load map", t.ElapsedMs() / 1000, 0, map_dir.string()});
    } catch (const std::exception& e) {
      problem(std::string("the map could not be loaded: ") + e.what());
    }
  }
  if (map) {
    report.facts.push_back({"map", fmt::format("{} ({} points, {} dense points, {} images, source {})", map_dir.string(),
                                               map->points.size(), map->dense.size(), map->images.size(),
                                               map->info.value("source", std::string("?")))});
    MapPictureOptions picture;
    report.map_pictures.push_back({"map points coloured by height (white dots: mapping cameras)", RenderMapPicture(*map, picture)});
    picture.color_by_height = false;
    picture.elevation_deg = 80;
    report.map_pictures.push_back({"map points in their colours, seen from above", RenderMapPicture(*map, picture)});
  }

  // 3. Per-frame: localise, complete with every method, evaluate.
  // The map prepared for reprojection once, for the pipeline and the baselines.
  std::shared_ptr<const MapReprojector> reprojector;
  std::unique_ptr<QueryPipeline> pipeline;
  Kapture query, gt;
  if (map) {
    try {
      query = ReadKapture(dataset / "query");
      gt = ReadKapture(dataset / "query_gt");
    } catch (const std::exception& e) {
      problem(std::string("the query frames could not be read: ") + e.what());
    }
    QueryPipelineOptions options;
    // The map's own models (dnd map trains them on the venue), as dnd query takes them.
    options.depth.completion.model_path = o.model.empty() ? VenueModelPath(map_dir) : o.model;
    options.depth.segmenter.model_path = VenueSegmenterPath(map_dir);
    options.depth.completion.threads = o.threads;
    try {
      reprojector = std::make_shared<const MapReprojector>(*map);
      pipeline = QueryPipeline::Create(map, reprojector, options);
    } catch (const std::exception& e) {
      problem(std::string("the network completion could not start (rows 'network' not run): ") + e.what());
      options.depth.completion.method = CompletionMethod::kPrior;
      try {
        if (!reprojector) reprojector = std::make_shared<const MapReprojector>(*map);
        pipeline = QueryPipeline::Create(map, reprojector, options);
      } catch (const std::exception& e2) {
        problem(std::string("localisation could not start: ") + e2.what());
      }
    }
  }
  const bool have_network = pipeline && pipeline->Describe().value("method", "") == "network";
  std::vector<MethodRun> methods;
  auto add_method = [&](const std::string& name, const std::string& note) {
    MethodRun m;
    m.name = name;
    m.note = note;
    DepthEvalOptions eval;
    eval.max_depth = o.max_depth;
    m.evaluator = std::make_unique<DepthEvaluator>(eval);
    m.by_depth = std::make_unique<AbsRelByDepth>(0.1, o.max_depth, 0.5);
    methods.push_back(std::move(m));
    return &methods.back();
  };
  std::vector<ReportMethod> not_run;
  if (pipeline) {
    if (have_network) {
      add_method("network", "the shipped model at the estimated pose (the product path)");
      add_method("network @ GT pose", "the same at the GT pose: the localisation's share of the error");
    } else {
      not_run.push_back({"network", nullptr, "the model could not be loaded"});
    }
    for (const auto& name : o.baselines) {
      DepthPipelineOptions d;
      try {
        d.completion.method = CompletionMethodFromString(name);
        d.completion.threads = o.threads;
        auto depth = std::make_unique<DepthPipeline>(reprojector, d);
        add_method(name, "")->depth = std::move(depth);
      } catch (const std::exception& e) {
        problem("baseline " + name + " could not start: " + e.what());
        not_run.push_back({name, nullptr, e.what()});
      }
    }
  }

  Trajectories estimate;
  std::unique_ptr<StagingDir> pred_staging;
  std::unique_ptr<PredictionWriter> pred_writer;
  if (pipeline && have_network) {
    pred_staging = std::make_unique<StagingDir>(o.out / "pred_network");
    pred_writer = std::make_unique<PredictionWriter>(pred_staging->path(), query);
  }
  std::vector<int> prior_points;
  double localize_ms = 0;
  int registered = 0;
  const size_t n = pipeline ? query.records_camera.size() : 0;
  std::vector<size_t> shown;
  for (int k = 0; k < o.report_frames && n > 0; ++k) {
    const size_t i = o.report_frames == 1 ? 0 : k * (n - 1) / (o.report_frames - 1);
    if (shown.empty() || shown.back() != i) shown.push_back(i);
  }
  ProgressBar progress("demo: query frames", n);
  for (size_t i = 0; i < n; ++i) {
    const KaptureRecord& record = query.records_camera[i];
    try {
      const Camera& camera = query.Sensor(record.sensor_id).camera;
      const cv::Mat image = ReadImage(RecordPath(dataset / "query", record).string());
      const KaptureRecord* depth_record = gt.DepthRecordFor(record);
      if (!depth_record) throw InputError((dataset / "query_gt").string(), 0, "no GT depth for " + record.path);
      Camera depth_camera = gt.sensors.count(depth_record->sensor_id) ? gt.Sensor(depth_record->sensor_id).camera : camera;
      if (depth_camera.width <= 0) depth_camera = camera;
      const cv::Mat gt_depth = ReadKaptureDepth(RecordPath(dataset / "query_gt", *depth_record).string(),
                                                depth_camera.width, depth_camera.height);
      const cv::Mat mask = ReadMaskIfPresent(dataset / "query_gt", record.path);
      const auto gt_pose = gt.CamFromWorld(record);

      const QueryResult q = pipeline->Query(image, camera, true);
      localize_ms += q.timing_ms.at("localize");
      std::map<std::string, cv::Mat> predictions;
      if (q.registered()) {
        ++registered;
        estimate[{record.timestamp, record.sensor_id}] = q.localization.cam_from_world;
      }
      prior_points.push_back(q.registered() ? q.prior_points : -1);
      if (pred_writer)
        pred_writer->Add(record, q.depth,
                         q.registered() ? std::optional<Rigid3d>(q.localization.cam_from_world) : std::nullopt,
                         o.max_depth);
      for (auto& m : methods) {
        cv::Mat pred;
        if (m.name == "network") {
          pred = q.depth;
          if (q.registered()) m.ms += q.timing_ms.at("reproject") + q.timing_ms.at("occluders") + q.timing_ms.at("complete");
        } else if (m.name == "network @ GT pose") {
          if (gt_pose) {
            const QueryResult at_gt = pipeline->DepthAtPose(image, camera, *gt_pose, cv::Mat());
            pred = at_gt.depth;
            m.ms += at_gt.timing_ms.at("total");
          }
        } else if (q.registered()) {
          Timer t;
          pred = m.depth->Run(image, camera, q.localization.cam_from_world).depth;
          m.ms += t.ElapsedMs();
        }
        if (!pred.empty()) ++m.frames;
        m.evaluator->AddFrame(record.path, gt_depth, pred, mask);
        m.by_depth->Add(gt_depth, pred);
        predictions[m.name] = pred;
      }
      if (std::find(shown.begin(), shown.end(), i) != shown.end()) {
        const double hi = Percentile(gt_depth, 0.98) * 1.1;
        const cv::Mat& net = predictions.count("network") ? predictions["network"] : cv::Mat();
        const std::string shown_method = have_network ? "network" : (methods.empty() ? "" : methods[0].name);
        const cv::Mat pred = predictions.count(shown_method) ? predictions[shown_method] : cv::Mat();
        ReportFrame frame;
        frame.name = record.path;
        frame.caption = q.registered()
            ? fmt::format("registered: {} inliers; {} prior points, {} prior pixels removed as occluders{}",
                          q.localization.num_inliers, q.prior_points, q.removed_pixels,
                          gt_pose ? fmt::format("; pose error {:.3f} m, {:.2f} deg",
                                                CenterErrorM(q.localization.cam_from_world, *gt_pose),
                                                RotationErrorDeg(q.localization.cam_from_world, *gt_pose))
                                  : "")
            : "not registered: " + q.localization.reason;
        frame.panels.push_back({"query", CaptionedPanel(image, "query")});
        frame.panels.push_back({"prior", CaptionedPanel(DepthPreview(q.prior, 0, hi), "sparse prior")});
        frame.panels.push_back({shown_method, CaptionedPanel(DepthPreview(pred, 0, hi), "prediction: " + shown_method)});
        frame.panels.push_back({"GT", CaptionedPanel(DepthPreview(gt_depth, 0, hi), "GT depth")});
        frame.panels.push_back({"error", CaptionedPanel(ErrorMapPreview(pred, gt_depth, 0.5, mask), "AbsRel error (people outlined)")});
        (void)net;
        report.frames.push_back(std::move(frame));
      }
    } catch (const std::exception& e) {
      problem("frame " + record.path + " failed: " + e.what());
      prior_points.push_back(-1);
    }
    progress.Tick();
  }
  progress.Finish();
  if (pipeline) {
    report.stage_times.push_back({"localise (per query)", localize_ms / 1000, static_cast<int>(n), "retrieval, matching, PnP, refinement"});
    for (const auto& m : methods)
      report.stage_times.push_back({"depth: " + m.name, m.ms / 1000, m.frames, "prior + occluder filter + completion"});
    report.facts.push_back({"query frames", fmt::format("{} ({} registered)", n, registered)});
    report.facts.push_back({"pipeline", pipeline->Describe().dump()});
  }

  // 4. Evaluation, outputs.
  nlohmann::json all_eval = nlohmann::json::object();
  std::vector<PlotSeries> depth_series, points_series;
  for (auto& m : methods) {
    const DepthEvalResult r = m.evaluator->Result();
    all_eval[m.name] = r.ToJson();
    report.methods.push_back({m.name, r.ToJson(), m.note});
    depth_series.push_back({m.name, m.by_depth->BinCenters(), m.by_depth->MeanAbsRel(), true});
    if (m.name == "network" || m.name == "ipbasic") {
      PlotSeries s{m.name, {}, {}, false};
      for (size_t i = 0; i < r.rows.size() && i < prior_points.size(); ++i) {
        if (!r.rows[i].has_prediction || prior_points[i] < 0 || r.rows[i].fb.pixels == 0) continue;
        s.x.push_back(prior_points[i]);
        s.y.push_back(r.rows[i].fb.abs_rel);
      }
      points_series.push_back(s);
    }
  }
  for (auto& m : not_run) report.methods.push_back(m);
  if (!methods.empty()) {
    PlotOptions p;
    p.title = "AbsRel vs GT depth (F+B)";
    p.x_label = "GT depth (m)";
    p.y_label = "mean AbsRel";
    report.plots_svg.push_back(RenderSvgPlot(depth_series, p));
    p.title = "AbsRel vs prior points per frame (F+B)";
    p.x_label = "map points in the prior";
    p.y_label = "frame AbsRel";
    report.plots_svg.push_back(RenderSvgPlot(points_series, p));
    WriteTextFile(o.out / "eval_depth.json", all_eval.dump(2) + "\n");
  }
  if (pipeline) {
    const PoseEvalResult pose = EvaluatePoses(gt, estimate);
    report.pose_eval = pose.ToJson();
    WriteTextFile(o.out / "eval_pose.json", report.pose_eval.dump(2) + "\n");
  }
  if (pred_writer) {
    pred_writer->Finish();
    pred_staging->Commit();
    reproduce += fmt::format(
        "dnd query --map {0} --input {1}/query --out {2}/pred_network\n"
        "dnd eval depth --gt {1}/query_gt --pred {2}/pred_network --json {2}/depth.json\n"
        "dnd eval pose --gt {1}/query_gt --est {2}/pred_network/sensors/trajectories.txt --json {2}/pose.json\n",
        map_dir.string(), dataset.string(), o.out.string());
  }
  report.summary =
      "A camera in a mapped venue gets its 6-DoF pose (retrieval, 2D-3D matching, PnP LO-RANSAC, "
      "refinement) and metric dense depth (the map reprojected at that pose as a sparse prior, "
      "occluded points removed, completed by the network), evaluated against ground truth next to "
      "classical completions measured in the same run.";
  report.problems = result.problems;
  result.report = o.out / "report.html";
  WriteHtmlReport(result.report, report);
  return result;
}

}  // namespace dnd
