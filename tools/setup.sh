#!/usr/bin/env bash
# segforce setup on Debian bookworm: installs what the build needs from Debian, builds, then runs one of
#   main    the main job: flow (a) at reduced size, F-hat profiles beside the model, with a plot
#   test    the test suite (CTest; the long 'reduced' group is left out: see README)
#   build   only installs and builds
# Usage: bash tools/setup.sh main|test|build    (BUILD_DIR=... to build elsewhere; JOBS=... make jobs)
set -euo pipefail
cd "$(dirname "$0")/.."
what="${1:-}"
case "$what" in main|test|build) ;; *) echo "usage: bash tools/setup.sh main|test|build" >&2; exit 2;; esac

BUILD_DIR="${BUILD_DIR:-build}"
JOBS="${JOBS:-$(nproc)}"
PACKAGES=(yade cmake g++ make libboost-python-dev libboost-serialization-dev libeigen3-dev python3-dev
          python3-numpy python3-matplotlib python3-mpmath libgtest-dev)

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "segforce: installing from Debian: ${missing[*]}"
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -q
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release
cmake --build "$BUILD_DIR" -j "$JOBS"

case "$what" in
  main)
    out="results/main-linear-gravity-reduced"
    # the fast CPU path (the offload's resident step on the CPU cores): per layer it agrees with YADE's own engines
    # within the statistical errors on this flow (README, "Large beds on a GPU"), at several times their speed
    "$BUILD_DIR/yade-segforce" -j "$JOBS" -n -x scripts/linear-gravity.py --size reduced --offload cpu --out "$out"
    echo "segforce: main job done: $out/forces.png (plot), $out/summary.json, $out/profiles.csv";;
  test)
    ctest --test-dir "$BUILD_DIR" -j "$JOBS" --output-on-failure -LE "reduced|nightly";;
esac
