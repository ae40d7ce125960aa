#!/usr/bin/env bash
# Installs every Debian 12 package spikefly needs to build, test and serve.
# Idempotent: packages already present are left alone. Used by the README,
# by .ci/run and by docker/Dockerfile.
#
#   scripts/install-deps.sh            # build + test + runtime
#   SPIKEFLY_DEPS=runtime scripts/install-deps.sh   # runtime libraries only
set -euo pipefail

build_pkgs=(
  build-essential cmake ninja-build pkg-config git ca-certificates curl
  libeigen3-dev
  libbullet-dev
  libboost1.81-dev
  nlohmann-json3-dev
  libcli11-dev
  libopencv-core-dev libopencv-imgproc-dev
  libpng-dev
  openmpi-bin libopenmpi-dev
  libgtest-dev libgmock-dev libbenchmark-dev
)
# The browser test of the dashboard: Debian's chromium driven by playwright-core.
browser_pkgs=(chromium)
# Node.js and npm run playwright-core; a machine that already has an npm
# (for example nodesource's nodejs, which bundles it) keeps its own.
command -v npm >/dev/null 2>&1 || browser_pkgs+=(nodejs npm)
# make fuzz (and the short fuzz runs of make test): clang's libFuzzer.
fuzz_pkgs=(clang-14 libclang-rt-14-dev)
# openmpi-bin: mpirun, for data-parallel training and sweeps over several processes.
runtime_pkgs=(
  libbullet3.24 libopencv-core406 libopencv-imgproc406 libpng16-16
  libopenmpi3 openmpi-bin
  ca-certificates curl
)

case "${SPIKEFLY_DEPS:-all}" in
  runtime) want=("${runtime_pkgs[@]}") ;;
  build)   want=("${build_pkgs[@]}") ;;
  all)     want=("${build_pkgs[@]}" "${browser_pkgs[@]}" "${fuzz_pkgs[@]}") ;;
  *) echo "install-deps: SPIKEFLY_DEPS must be runtime, build or all" >&2; exit 2 ;;
esac

missing=()
for p in "${want[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#want[@]} packages present"
  exit 0
fi
sudo=""
[ "$(id -u)" = 0 ] || sudo="sudo"
echo "install-deps: installing ${missing[*]}"
$sudo apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
