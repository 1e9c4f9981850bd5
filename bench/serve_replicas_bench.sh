#!/usr/bin/env bash
# Requests/s and latency through HAProxy with 1 and 2 `dnd serve` replicas
# (scripts/serve_replicas.sh), and of the one replica without HAProxy, on the tiny
# synthetic map (`dnd synth --preset tiny --seed 7`, 320x240), rounds alternated so
# that each setting sees the same machine. One JSON line per run on stdout
# (bench/replica_load.py's object with "setting" and "round" added).
#   bench/serve_replicas_bench.sh [DND=build/dnd] [WORK_DIR] [-- replica_load.py flags]
# Environment: ROUNDS (2), PORT (18500; replicas on PORT+1..), THREADS (2 per replica).
# WORK_DIR keeps the dataset and map (reused when present: the map takes ~1-2 min).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
dnd="${1:-$root/build/dnd}"
work="${2:-$(mktemp -d /tmp/dnd_replicas_bench.XXXXXX)}"
shift $(($# > 2 ? 2 : $#))
[[ "${1:-}" == "--" ]] && shift
rounds="${ROUNDS:-2}" port="${PORT:-18500}" threads="${THREADS:-2}"
[[ -x "$dnd" ]] || { echo "serve_replicas_bench: $dnd is not built" >&2; exit 2; }
log() { echo "[serve_replicas_bench] $*" >&2; }
mkdir -p "$work"
if [[ ! -f "$work/map/manifest.json" ]]; then
  log "dnd synth + dnd map (tiny, seed 7) into $work ..."
  rm -rf "$work/data" "$work/map"
  "$dnd" synth --preset tiny --seed 7 --out "$work/data" >"$work/synth.log" 2>&1
  "$dnd" map --input "$work/data/mapping" --out "$work/map" --threads 2 >"$work/map.log" 2>&1
fi

group=""
cleanup() { [[ -n "$group" ]] && kill -TERM -- "-$group" 2>/dev/null || true; }
trap cleanup EXIT

# run N: N replicas behind HAProxy; loads through HAProxy (and, with N = 1, the
# replica directly) with the given flags.
run() {
  local n="$1" round="$2"
  shift 2
  rm -rf "$work/replicas"
  # Its own process group, so that stopping it stops every replica and HAProxy.
  DND="$dnd" DND_REPLICAS_DIR="$work/replicas" setsid "$root/scripts/serve_replicas.sh" "$work/map" "$n" "$port" \
    --cameras "$work/data/query" --threads "$threads" >"$work/serve_replicas.out" 2>"$work/serve_replicas.err" &
  group=$!
  for _ in $(seq 1200); do
    grep -q "^ready" "$work/serve_replicas.out" && break
    kill -0 "$group" 2>/dev/null || { cat "$work/serve_replicas.err" >&2; exit 1; }
    sleep 0.1
  done
  grep -q "^ready" "$work/serve_replicas.out" || { log "replicas not ready within 120 s"; exit 1; }
  local targets=("haproxy-$n:$port")
  ((n == 1)) && targets+=("direct-1:$((port + 1))")
  for t in "${targets[@]}"; do
    python3 "$root/bench/replica_load.py" --port "${t#*:}" --query "$work/data/query" "$@" |
      python3 -c 'import json,sys; r=json.loads(sys.stdin.read()); r["setting"]=sys.argv[1]; r["round"]=int(sys.argv[2]); r["load_avg"]=open("/proc/loadavg").read().split()[0]; print(json.dumps(r))' \
        "${t%%:*}" "$round"
  done
  kill -TERM -- "-$group"
  wait "$group" 2>/dev/null || true
  group=""
}

for ((r = 1; r <= rounds; ++r)); do
  run 1 "$r" "$@"
  run 2 "$r" "$@"
done
