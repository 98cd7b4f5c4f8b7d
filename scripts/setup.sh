#!/usr/bin/env bash
# Installs every Debian 12 package that lhvis' build, tests and benchmarks need. Safe to run twice:
# when everything is installed already it does nothing.
set -euo pipefail

packages=(
  # build
  build-essential cmake ninja-build pkg-config git ccache
  # fuzzing (the fuzz preset: libFuzzer harnesses, fuzz/)
  clang-14 libfuzzer-14-dev
  # libraries
  libinsighttoolkit5-dev libtbb-dev libcli11-dev nlohmann-json3-dev libfmt-dev libpng-dev zlib1g-dev libisal-dev
  # the viewer: windows, widgets, OpenGL (Mesa's llvmpipe where there is no GPU)
  libglfw3-dev libimgui-dev libepoxy-dev libgl-dev libegl-dev libgl1-mesa-dri libegl-mesa0
  # MPI (lhvis analyze under mpirun, issue 15; -DLHVIS_BUILD_MPI=OFF builds without it)
  libopenmpi-dev openmpi-bin
  # tests and benchmarks
  libgtest-dev libgmock-dev googletest libbenchmark-dev
  # the Python module (import lhvis, python/) and its tests
  pybind11-dev python3-dev python3-numpy python3-pytest
  # peers for the benchmarks (bench/peers/*.py) and an X server for VTK's offscreen rendering
  python3 python3-numpy python3-scipy python3-sklearn python3-vtk9 xvfb xauth
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#packages[@]} packages are installed"
  exit 0
fi

sudo=""
if [ "$(id -u)" -ne 0 ]; then
  sudo="sudo"
fi
echo "setup: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -q
$sudo apt-get install -y -q --no-install-recommends "${missing[@]}"
echo "setup: done"
