#!/usr/bin/env bash
# The main job: install what is missing, build, run `dnd demo` on the built-in
# synthetic venue and print where its HTML report is.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
./build/dnd demo --out "${1:-demo_out}"
