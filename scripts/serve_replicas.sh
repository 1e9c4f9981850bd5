#!/usr/bin/env bash
# N `dnd serve` replicas over one map bundle behind HAProxy (deploy/haproxy/dnd.cfg):
#   scripts/serve_replicas.sh MAP N PORT [dnd serve flags...]
# Clients use http://HOST:PORT (HOST: $DND_HOST, default 127.0.0.1); replica i listens
# on PORT+i with --metrics (its Prometheus text at http://HOST:PORT+i/metrics), HAProxy's
# own metrics are at /haproxy/metrics on PORT. The flags after PORT go to every replica
# (e.g. --cameras DATA/query --threads 2 --queue 32); --threads and --queue also set
# each replica's maxconn in HAProxy. $DND is the binary (default build/dnd). Runs in the
# foreground until SIGTERM or Ctrl-C, then stops HAProxy and every replica (each answers
# what it holds first); logs and the generated config are in $DND_REPLICAS_DIR (default
# a new folder under /tmp, printed).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
usage() { echo "usage: $0 MAP N PORT [dnd serve flags...]" >&2; exit 2; }
(($# >= 3)) || usage
map="$1" n="$2" port="$3"
shift 3
dnd="${DND:-$root/build/dnd}"
host="${DND_HOST:-127.0.0.1}"
[[ -d "$map" ]] || { echo "serve_replicas: map bundle folder not found: $map" >&2; exit 2; }
[[ "$n" =~ ^[1-9][0-9]*$ ]] || { echo "serve_replicas: N must be a positive integer (got '$n')" >&2; exit 2; }
[[ "$port" =~ ^[0-9]+$ ]] && ((port >= 1 && port + n <= 65535)) ||
  { echo "serve_replicas: PORT must be in [1, $((65535 - n))] (got '$port')" >&2; exit 2; }
[[ -x "$dnd" ]] || { echo "serve_replicas: $dnd is not built (set DND=...)" >&2; exit 2; }
command -v haproxy >/dev/null || { echo "serve_replicas: haproxy is not installed (apt-get install haproxy)" >&2; exit 2; }

# maxconn per replica: the queries it admits (dnd serve's defaults unless given).
threads=2 queue=32
args=("$@")
for ((i = 0; i < ${#args[@]}; ++i)); do
  case "${args[i]}" in
    --threads) threads="${args[i + 1]:-$threads}" ;;
    --threads=*) threads="${args[i]#*=}" ;;
    --queue) queue="${args[i + 1]:-$queue}" ;;
    --queue=*) queue="${args[i]#*=}" ;;
  esac
done

work="${DND_REPLICAS_DIR:-$(mktemp -d /tmp/dnd_replicas.XXXXXX)}"
mkdir -p "$work"
log() { echo "[serve_replicas] $*" >&2; }
pids=()
stop() {
  trap - EXIT INT TERM
  # HAProxy first, so that no new query reaches a replica that is stopping.
  [[ -n "${haproxy_pid:-}" ]] && kill -TERM "$haproxy_pid" 2>/dev/null || true
  for pid in "${pids[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
  wait 2>/dev/null || true
  log "stopped (logs in $work)"
}
trap stop EXIT
trap 'exit 0' INT TERM

servers=""
for ((i = 1; i <= n; ++i)); do
  p=$((port + i))
  "$dnd" serve --map "$map" --host "$host" --port "$p" --metrics "$@" >"$work/replica$i.out" 2>"$work/replica$i.err" &
  pids+=($!)
  servers+="    server dnd$i $host:$p maxconn $((threads + queue))"$'\n'
done
for ((i = 1; i <= n; ++i)); do  # the map and models load, then each prints its port
  for _ in $(seq 1200); do
    grep -q "listening on" "$work/replica$i.out" && break
    kill -0 "${pids[i - 1]}" 2>/dev/null || { cat "$work/replica$i.err" >&2; log "replica $i exited"; exit 1; }
    sleep 0.1
  done
  grep -q "listening on" "$work/replica$i.out" || { log "replica $i did not listen within 120 s"; exit 1; }
done

# The shipped config with its `bind` line and `server` lines replaced.
awk -v bind="$host:$port" -v servers="$servers" '
  /^[[:space:]]*bind[[:space:]]/ { print "    bind " bind; next }
  /^[[:space:]]*server[[:space:]]/ { if (!done) printf "%s", servers; done = 1; next }
  { print }' "$root/deploy/haproxy/dnd.cfg" >"$work/haproxy.cfg"
haproxy -c -q -f "$work/haproxy.cfg"
haproxy -db -f "$work/haproxy.cfg" >"$work/haproxy.log" 2>&1 &
haproxy_pid=$!
for _ in $(seq 100); do
  curl -sf "http://$host:$port/v1/health" >/dev/null && break
  kill -0 "$haproxy_pid" 2>/dev/null || { cat "$work/haproxy.log" >&2; log "haproxy exited"; exit 1; }
  sleep 0.1
done
log "http://$host:$port -> $n replicas on ports $((port + 1))-$((port + n)) (pids ${pids[*]}; haproxy $haproxy_pid; logs in $work)"
echo "ready http://$host:$port"
# Until a signal or HAProxy's end: a replica that stops is HAProxy's to route around.
wait "$haproxy_pid" || true
log "haproxy exited: $(tail -3 "$work/haproxy.log")"
