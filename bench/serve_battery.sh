#!/usr/bin/env bash
# The malformed-request battery (issue 23) against a real `dnd serve` on a real tiny
# synthetic map, from outside the process (bench/serve_battery.py, standard library
# only): `dnd synth --preset tiny --seed 7` + `dnd map`, then `dnd serve` on a free
# loopback port, 2,000+ malformed requests from 4 clients, 100 slow connections with
# /v1/health asked meanwhile, valid queries and curl's form uploads afterwards; then
# SIGTERM, which must stop the server cleanly (exit 0). Prints one JSON object on
# stdout; exit 0 when every check holds.
#   bench/serve_battery.sh [DND=build/dnd] [WORK_DIR] [-- extra dnd serve flags]
# WORK_DIR keeps the dataset and map (reused when present: the map takes ~1-2 min).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
dnd="${1:-$root/build/dnd}"
work="${2:-$(mktemp -d /tmp/dnd_serve_battery.XXXXXX)}"
shift $(( $# > 2 ? 2 : $# ))
[[ "${1:-}" == "--" ]] && shift
[[ -x "$dnd" ]] || { echo "serve_battery: $dnd is not built" >&2; exit 2; }
mkdir -p "$work"
log() { echo "[serve_battery] $*" >&2; }

if [[ ! -f "$work/map/manifest.json" ]]; then
  log "dnd synth + dnd map (tiny, seed 7) into $work ..."
  rm -rf "$work/data" "$work/map"
  "$dnd" synth --preset tiny --seed 7 --out "$work/data" >"$work/synth.log" 2>&1
  "$dnd" map --input "$work/data/mapping" --out "$work/map" --threads 2 >"$work/map.log" 2>&1
fi
# The first query record: its camera id and image.
read -r camera image < <(awk -F', *' '!/^#/ && NF >= 3 {print $2, $3; exit}' "$work/data/query/sensors/records_camera.txt")
image="$work/data/query/sensors/records_data/$image"
[[ -f "$image" ]] || { echo "serve_battery: no query image at $image" >&2; exit 2; }

"$dnd" serve --map "$work/map" --cameras "$work/data/query" --host 127.0.0.1 --port 0 --threads 2 "$@" \
    >"$work/serve.out" 2>"$work/serve.err" &
pid=$!
trap 'kill "$pid" 2>/dev/null || true' EXIT
port=""
for _ in $(seq 1200); do  # the map and models load, then the port is printed
  port=$(sed -n 's/.*listening on http:\/\/[^:]*:\([0-9]*\).*/\1/p' "$work/serve.out")
  [[ -n "$port" ]] && break
  kill -0 "$pid" 2>/dev/null || { cat "$work/serve.err" >&2; echo "serve_battery: dnd serve exited" >&2; exit 1; }
  sleep 0.1
done
[[ -n "$port" ]] || { echo "serve_battery: dnd serve did not listen within 120 s" >&2; exit 1; }
log "dnd serve (pid $pid) on port $port, camera $camera; the battery ..."
set +e
result=$(python3 "$root/bench/serve_battery.py" --port "$port" --pid "$pid" --camera "$camera" --image "$image")
battery_rc=$?
set -e
kill -TERM "$pid"
set +e
wait "$pid"
serve_rc=$?
set -e
trap - EXIT
stopped=$(grep -o 'stopped after.*' "$work/serve.out" | head -1)
python3 - "$result" "$serve_rc" "$stopped" "$work" <<'PY'
import json, sys
r = json.loads(sys.argv[1]) if sys.argv[1] else {"ok": False, "error": "no battery output"}
r["serve_exit_after_sigterm"] = int(sys.argv[2])
r["serve_stopped"] = sys.argv[3]
r["work_dir"] = sys.argv[4]
r["checks"] = dict(r.get("checks", {}), clean_stop=int(sys.argv[2]) == 0)
r["ok"] = bool(r.get("ok")) and int(sys.argv[2]) == 0
print(json.dumps(r))
sys.exit(0 if r["ok"] else 1)
PY
