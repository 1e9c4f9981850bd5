#include "tools/venue_training.h"

#include <iostream>

#include <fmt/format.h>

#include "core/error.h"
#include "core/timer.h"
#include "datasets/synth_venue.h"
#include "depth/completion.h"
#include "depth/network/train_network.h"
#include "depth/network/train_segmenter.h"
#include "depth/people/person_segmenter.h"
#include "depth/people/segmenter_agreement.h"

namespace dnd {

void TrainVenueSegmenter(const VenueTrainingOptions& options, const fs::path& bundle, MapBuildReport* report) {
  // The venue's own people teach the segmenter (issue: the synthetic-only one finds
  // people in real rooms where there are none): fine-tuned from the shipped model
  // on the recording's frames with the transient test's mover masks as labels and
  // the sensor depth as head-width labels. Crowded synthetic frames are rehearsed
  // beside them, so that a recording with few people does not teach it that people
  // are rare (tiny seed 1, 2 people in its mapping run: F 0.234 -> 0.395 without).
  // Recordings with masks of their own use those with dnd train-segmenter instead.
  const bool own_masks = fs::is_directory(fs::path(options.input) / "masks");
  if (!report->transients.ran || own_masks || options.no_venue_segmenter) return;
  Timer segmenter_timer;
  // Fine-tuning on one recording's derived masks costs what the shipped model knew
  // about people seen otherwise (other heights, nearer: the query cameras'). Where
  // the shipped segmenter already finds the venue's movers (IoU with the mover masks
  // at the detection convention's 0.5), the venue keeps it: on the synthetic venue
  // it agrees at 0.52-0.88 and a fine-tuned model was worse on every seed's queries
  // (F 0.166 against 0.144); on the real Bonn crowd it agrees at 0.32 and on the
  // static TUM room at 0.06 (false people), where the venue model is needed
  // (docs/training.md, "Venue segmenter: trained only where the shipped one fails").
  if (options.keep_shipped_segmenter_iou <= 1) {
    const auto shipped = PersonSegmenter::Load(PersonSegmenterOptions{});  // no model_path: the shipped one
    const SegmenterAgreement agreement =
        MeasureSegmenterAgreement(*shipped, options.input, bundle, options.agreement_frames);
    report->venue_segmenter.shipped_iou = agreement.overlap.Iou();
    report->venue_segmenter.frames_scored = agreement.frames;
    if (agreement.overlap.Iou() >= options.keep_shipped_segmenter_iou) {
      report->venue_segmenter.trained = false;
      report->stage_seconds.push_back({"venue_segmenter", segmenter_timer.ElapsedMs() / 1000.0});
      report->notes.push_back(fmt::format(
          "venue segmenter: not trained: the shipped segmenter agrees with the recording's mover masks at IoU "
          "{:.3f} >= {} over {} frames",
          agreement.overlap.Iou(), options.keep_shipped_segmenter_iou, agreement.frames));
      return;
    }
  }
  TrainSegmenterOptions seg;
  const ScopedTempDir rehearsal_dir("dnd_map_rehearsal");
  const fs::path& rehearsal = rehearsal_dir.path();
  for (uint64_t seed : {100, 101}) {  // the shipped segmenter's own training seeds
    SynthOptions synth;
    synth.preset = SynthPreset::kTiny;
    synth.seed = seed;
    synth.train_depth = true;
    const fs::path dir = rehearsal / ("s" + std::to_string(seed));
    GenerateSyntheticVenue(synth, dir);
    seg.inputs.push_back(dir / "train");
    seg.scale_depth.push_back(dir / "train_gt");
  }
  seg.maps = {bundle};
  seg.init = DefaultSegmenterPath();
  seg.architecture_from_init = true;
  seg.scale = true;
  seg.scale_weight = 2.0;
  seg.steps = options.venue_segmenter_steps;
  seg.batch = 4;
  seg.crop_width = 320;
  seg.crop_height = 240;
  seg.learning_rate = 3e-4;
  // A person pixel the segmenter misses takes the background's depth (AbsRel ~1 on
  // it); a false one is painted near the surface it shows. The venue model, taught
  // by one recording's cameras, is less sure of people seen otherwise at query time,
  // so it decides at a lower probability (docs/training.md, "Venue segmenter").
  seg.person_threshold = options.venue_segmenter_threshold;
  seg.out = bundle / kVenueSegmenterFile;
  seg.threads = options.threads;
  const TrainSegmenterReport seg_report = TrainSegmenter(seg);
  report->venue_segmenter.trained = true;
  report->stage_seconds.push_back({"venue_segmenter", segmenter_timer.ElapsedMs() / 1000.0});
  report->notes.push_back("venue " + seg_report.Summary() + " -> " +
                          (fs::path(options.out) / kVenueSegmenterFile).string());
}

void TrainVenueNetwork(const VenueTrainingOptions& options, const fs::path& bundle, MapBuildReport* report,
                       const fs::path& mvs_depth) {
  // The completion network learns the venue too. A recording with depth supervises
  // it directly: the shipped model fine-tuned with L1 to the recording's own sensor
  // depth, people included, from priors reprojected from this map with the movers
  // (the recording's masks, else the transient test's) taken out, as at query time.
  // Self-supervision (photometric + FSC + NSC) on the same frames was worse than the
  // shipped model on the Bonn crowd (the camera turns on the spot, so neighbouring
  // frames hardly constrain depth); the sensor depth is what such a recording has.
  // A recording without depth has the MVS depth maps instead, where they passed the
  // geometric consistency test (elsewhere, 0: no supervision), on the map's own poses
  // (WriteMvsDepthKapture links its images), so that --poses unknown trains too.
  const bool from_mvs = report->source == "sfm" && !mvs_depth.empty();
  if ((report->source != "depth" && !from_mvs) || options.no_venue_network) return;
  Timer network_timer;
  TrainNetworkOptions net;
  net.maps = {bundle};
  net.inputs = {from_mvs ? mvs_depth : fs::path(options.input)};
  net.supervised = net.inputs;
  net.init = DefaultModelPath();
  net.architecture_from_init = true;
  net.steps = options.venue_network_steps;
  net.batch = 4;
  net.num_scales = 2;
  net.learning_rate = 1e-4;
  net.prior_masks = "gt";
  net.threads = options.threads;
  net.checkpoint_every = options.venue_network_steps + 1;  // no checkpoint inside the bundle
  net.out = bundle / kVenueModelFile;
  net.log = bundle / "completion_net.loss.csv";
  try {
    const TrainNetworkReport net_report = TrainNetwork(net);
    report->notes.push_back(std::string("venue network") + (from_mvs ? " (supervised by the MVS depth)" : "") + ": " +
                            net_report.Summary() + " -> " +
                            (fs::path(options.out) / kVenueModelFile).string());
  } catch (const InputError& e) {
    // The bundle is complete without it (queries use the shipped model); say why.
    std::cerr << "WARNING: dnd map: no venue network (" << e.what() << "); queries use the shipped model\n";
    report->notes.push_back(std::string("venue network skipped: ") + e.what());
  }
  report->stage_seconds.push_back({"venue_network", network_timer.ElapsedMs() / 1000.0});
}

}  // namespace dnd
