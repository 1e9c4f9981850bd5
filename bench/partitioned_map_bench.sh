#!/usr/bin/env bash
# Partitioned mapping against one build, in the same run (docs/mapping.md, "Partitioned mapping"):
# renders a synthetic venue, builds it with K = 1 (the baseline) and each K given, back to back,
# then per map the prior at the GT poses (dnd depth --method prior --masks gt, dnd eval depth) and
# localisation (dnd localize, dnd eval pose). Prints one JSON object per map, then a summary.
#
#   bench/partitioned_map_bench.sh build/dnd WORKDIR [PRESET] [MAPPING_FRAMES] [SEED] [K...] [-- MAP FLAGS]
#   e.g. bench/partitioned_map_bench.sh build/dnd /tmp/pm venue 1600 1 4            (the docs' row, ~25 min)
#        bench/partitioned_map_bench.sh build/dnd /tmp/pm tiny 40 7 2 4 -- --dense
set -euo pipefail
dnd=$(realpath "$1"); work=$2; preset=${3:-tiny}; frames=${4:-40}; seed=${5:-7}
shift $(( $# < 5 ? $# : 5 ))
ks=(1); flags=()
while [[ $# -gt 0 && $1 != -- ]]; do ks+=("$1"); shift; done
[[ $# -gt 0 ]] && shift && flags=("$@")
mkdir -p "$work"; ds=$work/${preset}_${frames}_s$seed
[[ -d $ds ]] || nice "$dnd" synth --preset "$preset" --seed "$seed" --mapping-frames "$frames" --threads 2 --out "$ds" >&2
for k in "${ks[@]}"; do
  part=(); [[ $k == 1 ]] || part=(--partitions "$k")
  /usr/bin/time -f "%e %M" -o "$work/k$k.time" nice "$dnd" map --input "$ds/mapping" --out "$work/map_k$k" --source depth \
    --no-venue-segmenter --no-venue-network --threads 2 "${part[@]}" "${flags[@]}" > "$work/map_k$k.log" 2>&1
done
for k in "${ks[@]}"; do
  m=$work/map_k$k; w=$work/eval_k$k; rm -rf "$w"; mkdir -p "$w"
  nice "$dnd" depth --map "$m" --input "$ds/query" --poses "$ds/query_gt/sensors/trajectories.txt" --out "$w/prior" \
    --method prior --masks gt --gt "$ds/query_gt" --threads 2 > "$w/depth.log" 2>&1
  nice "$dnd" eval depth --gt "$ds/query_gt" --pred "$w/prior" --json "$w/depth.json" > /dev/null
  nice "$dnd" localize --map "$m" --input "$ds/query" --out "$w/est.txt" --threads 2 > "$w/loc.log" 2>&1
  nice "$dnd" eval pose --gt "$ds/query_gt" --est "$w/est.txt" --json "$w/pose.json" > /dev/null
  read -r wall rss < "$work/k$k.time"
  python3 - "$k" "$m" "$w" "$wall" "$rss" "$(du -sk "$m" | cut -f1)" <<'PY'
import json, sys
k, m, w, wall, rss, kb = sys.argv[1:]
d = json.load(open(w + "/depth.json")); p = json.load(open(w + "/pose.json")); man = json.load(open(m + "/manifest.json"))
print(json.dumps({"partitions": int(k), "build_s": float(wall), "max_rss_kb": int(rss), "bundle_kb": int(kb),
                  "points": man["points"], "dense_points": man.get("dense_points", 0),
                  "prior_abs_rel": d["F+B"]["abs_rel"], "prior_coverage": d["F+B"]["coverage"],
                  "registered": p["registered"], "queries": p["queries"], "recall": p["recall"],
                  "merge": man.get("merge")}))
PY
done
