#!/usr/bin/env bash
# Runs libFuzzer targets (fuzz/) for N minutes each, with ASan + UBSan, starting from the
# seed corpora in fuzz/corpus/<target> (new inputs go to a scratch corpus, so the
# repository's stays small), PARALLEL targets at a time (one fuzzing process each, under
# nice -n ${DND_FUZZ_NICE:-19}), and prints one JSON line per target:
#   {"target", "minutes", "executions", "crashes", "hangs", "leaks", "ooms", "corpus", "exit"}
#   bench/fuzz.sh [MINUTES=10] [PARALLEL=2] [TARGETS...]     (default: all six)
# Needs clang with libFuzzer (Debian: apt-get install clang; scripts/install_deps.sh
# with DND_WITH_FUZZ=1). Builds into build-fuzz/ (its own folder: every library is
# instrumented). Findings (crash-*, timeout-* = hangs over 10 s, leak-*, oom-*) are
# written to build-fuzz/fuzz/findings/<target>/ (emptied when the target runs again), each log to build-fuzz/fuzz/<target>.log.
# Reproduce one: build-fuzz/fuzz/fuzz_<target> FILE; once fixed, add FILE (small) to
# fuzz/corpus/<target>/ so that the FuzzReplay test keeps it.
set -euo pipefail
cd "$(dirname "$0")/.."
minutes=${1:-10}
parallel=${2:-2}
shift $(( $# > 2 ? 2 : $# ))
targets=("$@")
(( ${#targets[@]} )) || targets=(kapture colmap map_bundle image png http_request)
nice_level=${DND_FUZZ_NICE:-19}

command -v clang++ >/dev/null || { echo "bench/fuzz.sh: clang++ is not installed (apt-get install clang)" >&2; exit 2; }
if [[ ${DND_FUZZ_NO_BUILD:-0} != 1 ]]; then  # 1: the binaries are built already
cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_COMPILER=clang \
      -DCMAKE_CXX_COMPILER=clang++ -DDND_FUZZ=ON -DDND_BUILD_TESTS=OFF -DDND_BUILD_BENCH=OFF >/dev/null
nice -n 10 cmake --build build-fuzz -j"$parallel" --target $(printf 'fuzz_%s ' "${targets[@]}") >&2
fi

# The folder readers write each input's files to the temp folder: keep that in memory.
[[ -d /dev/shm && -z ${TMPDIR:-} ]] && export TMPDIR=/dev/shm
export ASAN_OPTIONS=detect_leaks=1:allocator_may_return_null=1:abort_on_error=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
count() { find "$1" -maxdepth 1 -type f -name "$2" | wc -l; }
run_one() {
  local t=$1 work=build-fuzz/fuzz/work/$1 findings=build-fuzz/fuzz/findings/$1 log=build-fuzz/fuzz/$1.log rc
  rm -rf "$findings"  # this run's findings only
  mkdir -p "$work" "$findings"
  local tmp
  tmp=$(mktemp -d "${TMPDIR:-/tmp}/dnd_fuzz.XXXXXX")  # the readers' files, removed after
  set +e
  TMPDIR="$tmp" nice -n "$nice_level" build-fuzz/fuzz/fuzz_"$t" "$work" "fuzz/corpus/$t" -max_total_time=$((minutes * 60)) \
      -timeout=10 -rss_limit_mb=2048 -max_len=65536 -artifact_prefix="$findings/" -print_final_stats=1 >"$log" 2>&1
  rc=$?
  set -e
  rm -rf "$tmp"
  local execs
  # The last report (a crash prints the final stats twice).
  execs=$(grep -ho 'stat::number_of_executed_units: *[0-9]*' "$log" | awk '{n=$2} END {print n+0}')
  echo "{\"target\": \"$t\", \"minutes\": $minutes, \"executions\": $execs, \"crashes\": $(count "$findings" 'crash-*'),"\
       "\"hangs\": $(count "$findings" 'timeout-*'), \"leaks\": $(count "$findings" 'leak-*'),"\
       "\"ooms\": $(count "$findings" 'oom-*'), \"corpus\": $(count "$work" '*'), \"exit\": $rc}" >"$log.json"
}
for (( i = 0; i < ${#targets[@]}; i += parallel )); do
  for t in "${targets[@]:i:parallel}"; do run_one "$t" & done
  wait
  for t in "${targets[@]:i:parallel}"; do cat "build-fuzz/fuzz/$t.log.json"; done
done
