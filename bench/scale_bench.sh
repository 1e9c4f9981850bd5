#!/usr/bin/env bash
# How cost grows with the mapping run (issue 22 item 1): the synthetic `venue` rendered with N
# mapping frames for each N given (no train video: it is not mapped), each built with `dnd map` (sensor depth, no venue models: their
# cost is per training step, not per frame), then `dnd query` on the venue's queries. Per N: build
# wall time and per-stage seconds (the manifest's timings_s), peak RSS, bundle size, points,
# localisation and depth ms per query (medians), registered and recall (0.1 m, 1 deg). Then the
# growth exponent of each (least squares of log cost on log N, over all N and over N >= 400).
# One JSON object on stdout.
#
#   bench/scale_bench.sh build/dnd WORKDIR [SEED] [N...] [-- MAP FLAGS]
#   e.g. bench/scale_bench.sh build/dnd /tmp/scale 1 100 400 1600 6400
# By default the hall stays the venue preset's (40 x 24 m): N grows the run's density over one
# venue. With SCALE_HALL=1 the hall grows with N instead (each side x sqrt(N / 400), so N = 400 is
# the preset and the frames per square metre stay the same; at most 200 m a side): N grows the venue.
set -euo pipefail
dnd=$(realpath "$1"); work=$2; seed=${3:-1}
shift $(( $# < 3 ? $# : 3 ))
ns=(); flags=()
while [[ $# -gt 0 && $1 != -- ]]; do ns+=("$1"); shift; done
[[ $# -gt 0 ]] && shift && flags=("$@")
[[ ${#ns[@]} -gt 0 ]] || ns=(100 400 1600)
mkdir -p "$work"
rows=$work/rows.jsonl; : > "$rows"
for n in "${ns[@]}"; do
  hall=(); tag=""
  if [[ ${SCALE_HALL:-0} == 1 ]]; then
    read -r length width < <(python3 -c "import math; s = math.sqrt($n / 400); print(min(200, 40 * s), min(200, 24 * s))")
    hall=(--hall-length "$length" --hall-width "$width"); tag=_hall
  fi
  ds=$work/venue${tag}_${n}_s$seed; m=$work/map_$n; q=$work/query_$n
  [[ -d $ds ]] || nice "$dnd" synth --preset venue --seed "$seed" --mapping-frames "$n" --train-sequences 0 "${hall[@]}" \
    --threads 2 --out "$ds" >&2
  /usr/bin/time -f "%e %M" -o "$work/map_$n.time" nice "$dnd" map --input "$ds/mapping" --out "$m" --source depth \
    --no-venue-segmenter --no-venue-network --threads 2 "${flags[@]}" > "$work/map_$n.log" 2>&1
  rm -rf "$q"
  nice "$dnd" query --map "$m" --input "$ds/query" --out "$q" --threads 2 > "$work/query_$n.log" 2>&1
  nice "$dnd" eval pose --gt "$ds/query_gt" --est "$q/sensors/trajectories.txt" --json "$work/pose_$n.json" > /dev/null
  read -r wall rss < "$work/map_$n.time"
  python3 - "$n" "$m" "$wall" "$rss" "$(du -sk "$m" | cut -f1)" "$work/query_$n.log" "$work/pose_$n.json" >> "$rows" <<'PY'
import json, re, sys
n, m, wall, rss, kb, qlog, pose = sys.argv[1:]
man = json.load(open(m + "/manifest.json")); p = json.load(open(pose))
line = next(l for l in open(qlog) if l.startswith("median ms per stage:"))
stages = dict((k, float(v)) for k, v in re.findall(r"(\S+) ([0-9.]+)", line.split(":", 1)[1]))
print(json.dumps({"mapping_frames": int(n), "build_s": float(wall), "max_rss_kb": int(rss), "bundle_kb": int(kb),
                  "points": man["points"], "dense_points": man.get("dense_points", 0),
                  "stage_s": man.get("timings_s", {}), "query_ms": stages,
                  "registered": p["registered"], "queries": p["queries"], "recall": p["recall"]}))
PY
  tail -1 "$rows" >&2
done
python3 - "$rows" <<'PY'
import json, math, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
def slope(pairs):
    pairs = [(math.log(n), math.log(v)) for n, v in pairs if v > 0]
    if len(pairs) < 2: return None
    mx = sum(x for x, _ in pairs) / len(pairs); my = sum(y for _, y in pairs) / len(pairs)
    sxx = sum((x - mx) ** 2 for x, _ in pairs)
    return None if sxx == 0 else round(sum((x - mx) * (y - my) for x, y in pairs) / sxx, 3)
series = {"build_s": lambda r: r["build_s"], "max_rss_kb": lambda r: r["max_rss_kb"],
          "bundle_kb": lambda r: r["bundle_kb"], "localize_ms": lambda r: r["query_ms"].get("localize", 0),
          "reproject_ms": lambda r: r["query_ms"].get("reproject", 0), "complete_ms": lambda r: r["query_ms"].get("complete", 0),
          "query_total_ms": lambda r: r["query_ms"].get("total", 0)}
for stage in sorted({s for r in rows for s in r["stage_s"]}):
    series["stage_s." + stage] = (lambda st: lambda r: r["stage_s"].get(st, 0))(stage)
exponents = {k: {"all": slope([(r["mapping_frames"], f(r)) for r in rows]),
                 "from_400": slope([(r["mapping_frames"], f(r)) for r in rows if r["mapping_frames"] >= 400])}
             for k, f in series.items()}
print(json.dumps({"rows": rows, "growth_exponents": exponents}, indent=1))
PY
