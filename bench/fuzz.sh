#!/usr/bin/env bash
# Runs every libFuzzer target (fuzz/) for N minutes each, with ASan + UBSan, starting
# from the seed corpora in fuzz/corpus/<target> (new inputs go to a scratch corpus, so
# the repository's stays small), and prints one JSON line per target.
#   bench/fuzz.sh [MINUTES=10] [JOBS=2] [TARGETS...]
# Needs clang with libFuzzer (Debian: apt-get install clang; scripts/install_deps.sh
# with DND_WITH_FUZZ=1). Builds into build-fuzz/ (its own folder: every library is
# instrumented). Crashes, leaks and timeouts are written to build-fuzz/fuzz/findings/<target>/.
set -euo pipefail
cd "$(dirname "$0")/.."
minutes=${1:-10}
jobs=${2:-2}
shift $(( $# > 2 ? 2 : $# ))
targets=("$@")
(( ${#targets[@]} )) || targets=(kapture colmap map_bundle image http_request)

command -v clang++ >/dev/null || { echo "bench/fuzz.sh: clang++ is not installed (apt-get install clang)" >&2; exit 2; }
cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_COMPILER=clang \
      -DCMAKE_CXX_COMPILER=clang++ -DDND_FUZZ=ON -DDND_BUILD_TESTS=OFF -DDND_BUILD_BENCH=OFF >/dev/null
cmake --build build-fuzz -j"$jobs" --target $(printf 'fuzz_%s ' "${targets[@]}")

export ASAN_OPTIONS=detect_leaks=1:allocator_may_return_null=1:abort_on_error=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
for t in "${targets[@]}"; do
  work=build-fuzz/fuzz/work/$t findings=build-fuzz/fuzz/findings/$t
  mkdir -p "$work" "$findings"
  log=build-fuzz/fuzz/$t.log
  set +e
  build-fuzz/fuzz/fuzz_$t "$work" "fuzz/corpus/$t" -max_total_time=$((minutes * 60)) -timeout=10 \
      -rss_limit_mb=2048 -max_len=65536 -jobs="$jobs" -workers="$jobs" -artifact_prefix="$findings/" \
      -print_final_stats=1 >"$log" 2>&1
  rc=$?
  set -e
  execs=$(grep -ho 'stat::number_of_executed_units: *[0-9]*' "$log" fuzz-*.log 2>/dev/null | awk '{s+=$2} END {print s+0}')
  found=$(find "$findings" -type f | wc -l)
  echo "{\"target\": \"$t\", \"minutes\": $minutes, \"jobs\": $jobs, \"executions\": $execs, \"findings\": $found, \"exit\": $rc}"
  rm -f fuzz-*.log
done
