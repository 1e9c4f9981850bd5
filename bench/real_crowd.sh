#!/usr/bin/env bash
# The real crowd protocol (issue "Real crowded recordings"), one run, JSON out:
#   Bonn RGB-D Dynamic "crowd" sample (../shared/data/bonn_crowd_dev): the map from
#   map/ without masks, as a venue recording comes, then every frame of query/ as a
#   query. Measures, in the same run:
#   - map build time with the transient test and without it (--keep-transients, the
#     baseline), and the venue segmenter's and venue network's training times;
#   - the ghost rate of the sparse prior at the GT poses (B near_25: prior pixels
#     outside the person masks more than 25 % nearer than GT), both maps;
#   - default `dnd query` (F+B, F, B, poses), and at its localised poses every
#     completion method with the same (venue) masks, and the shipped segmenter.
# Usage: bench/real_crowd.sh [DATA_DIR] [WORK_DIR] [DND]   (prints the JSON on stdout)
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
data="${1:-$root/../shared/data/bonn_crowd_dev}"
work="${2:-$(mktemp -d /tmp/dnd_real_crowd.XXXXXX)}"
dnd="${3:-$root/build/dnd}"
[[ -d "$data/map" && -d "$data/query" ]] || { echo "real_crowd: $data has no map/ and query/" >&2; exit 2; }
[[ -x "$dnd" ]] || { echo "real_crowd: $dnd is not built" >&2; exit 2; }
mkdir -p "$work"
cd "$work"
log() { echo "[real_crowd] $*" >&2; }
seconds() { local s e; s=$(date +%s.%N); "$@" > /dev/null 2>&1; e=$(date +%s.%N); awk "BEGIN {print $e - $s}"; }

"$dnd" import tum --in "$data/map" --out map_ds > /dev/null
"$dnd" import tum --in "$data/query" --out q_ds --query-every 1 --masks "$data/query/masks" > /dev/null
log "mapping (transient test, the default) ..."
t_map=$(seconds "$dnd" map --input map_ds/mapping --out map --dense --threads 2 --json map.json)
log "mapping (--keep-transients, the baseline) ..."
t_keep=$(seconds "$dnd" map --input map_ds/mapping --out map_keep --dense --keep-transients --no-venue-network --threads 2 --json map_keep.json)

eval_json() { "$dnd" eval depth --gt q_ds/query_gt --pred "$1" --json "$1.json" > /dev/null; }
gt_poses=q_ds/query_gt/sensors/trajectories.txt
for m in map map_keep; do
  "$dnd" depth --map $m --input q_ds/query --poses $gt_poses --method prior --masks none --out prior_$m > /dev/null
  eval_json prior_$m
done
log "dnd query (defaults) ..."
"$dnd" query --map map --input q_ds/query --out query --threads 2 > query.log 2>&1
eval_json query
"$dnd" eval pose --gt q_ds/query_gt --est query --json pose.json > /dev/null
est=query/sensors/trajectories.txt
for method in network ground-contact bilateral ipbasic nearest; do
  "$dnd" depth --map map --input q_ds/query --poses $est --method $method --out d_$method > /dev/null 2>&1
  eval_json d_$method
done
"$dnd" depth --map map --input q_ds/query --poses $est --segmenter "$root/models/person_segmenter.pt" \
  --out d_shipped_segmenter > /dev/null 2>&1
eval_json d_shipped_segmenter
"$dnd" depth --map map --input q_ds/query --poses $est --model "$root/models/dnd_small.pt" \
  --out d_shipped_network > /dev/null 2>&1
eval_json d_shipped_network

python3 - "$t_map" "$t_keep" <<'EOF'
import json, sys
t_map, t_keep = float(sys.argv[1]), float(sys.argv[2])
def rows(name):
    j = json.load(open(name + ".json"))
    return {k: {m: j[k][m] for m in ("abs_rel", "d1", "near_25", "coverage")} for k in ("F+B", "F", "B")}
build = json.load(open("map.json"))
stages = build["timings_s"]
segmenter_s = stages.get("venue_segmenter", 0.0)
network_s = stages.get("venue_network", 0.0)
out = {
    "map_seconds": {"transient_test": t_map, "keep_transients_baseline": t_keep,
                    "venue_segmenter": segmenter_s, "venue_network": network_s,
                    "transient_overhead": (t_map - segmenter_s - network_s) / t_keep - 1.0},
    "transients": build.get("transients", {}),
    "ghost_rate_prior_gt_poses": {"map": rows("prior_map")["B"]["near_25"],
                                  "keep_transients": rows("prior_map_keep")["B"]["near_25"]},
    "pose": json.load(open("pose.json")),
    "query_default": rows("query"),
    "methods_at_query_poses": {m: rows("d_" + m) for m in ("network", "ground-contact", "bilateral", "ipbasic", "nearest")},
    "shipped_segmenter": rows("d_shipped_segmenter"),
    "shipped_network": rows("d_shipped_network"),
}
print(json.dumps(out, indent=2))
EOF
