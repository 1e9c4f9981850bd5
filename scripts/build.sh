#!/usr/bin/env bash
# Installs missing Debian packages, then configures and builds dnd (Release) in ./build.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install_deps.sh
jobs="${DND_JOBS:-$(nproc)}"
# Relative paths in ccache keys, so clones in other folders reuse compiled objects.
export CCACHE_BASEDIR="$(pwd)"
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$jobs"
