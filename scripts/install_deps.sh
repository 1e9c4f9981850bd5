#!/usr/bin/env bash
# Installs the Debian (bookworm) packages dnd needs to build, test and run.
# Safe to re-run: it only calls apt when something is missing.
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build pkg-config git
  colmap
  libceres-dev libeigen3-dev
  libopencv-dev libopencv-contrib-dev
  libflann-dev libpcl-dev
  libtorch-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libcli11-dev nlohmann-json3-dev libspdlog-dev libfmt-dev libcpp-httplib-dev
  prometheus-cpp-dev
  libtbb-dev libsqlitecpp-dev libyaml-cpp-dev zlib1g-dev libdeflate-dev
  curl ccache
  haproxy  # in front of dnd serve replicas (deploy/haproxy/, scripts/serve_replicas.sh, the ServeReplicas test)
  slurm-wlm munge  # dnd map --scheduler slurm; scripts/slurm_local_cluster.sh and the PartitionedMapSlurm test
)
# Optional: headless browser used by the report test (skips when absent).
if [[ "${DND_WITH_BROWSER:-1}" == "1" ]]; then PACKAGES+=(chromium); fi
# Optional: clang with libFuzzer for bench/fuzz.sh (the normal build does not need it).
if [[ "${DND_WITH_FUZZ:-0}" == "1" ]]; then PACKAGES+=(clang); fi

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if ((${#missing[@]} == 0)); then
  echo "[install_deps] all ${#PACKAGES[@]} packages present"
  exit 0
fi

echo "[install_deps] installing: ${missing[*]}"
SUDO=""
if [[ $(id -u) -ne 0 ]]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
