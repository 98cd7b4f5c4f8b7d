#!/usr/bin/env bash
# The GPU benchmark of issue 14, from nothing: builds lhvis (cmake --preset release, in
# build/gpu-bench), prints the GPU model (nvidia-smi and GL_RENDERER), checks the OpenGL ray
# caster's picture against the CPU one (PSNR, >= 40 dB required) and reports frames per second
# at 1920x1080 for engine, bonsai
# and a 512^3 uint16 volume (the nested-spheres phantom), with the automatic LH transfer function
# (`lhvis render --tf auto`: the analysis and clustering first), shading and step 0.5.
#
#   bench/gpu/run_gpu_bench.sh [DATA_DIR] [--quick] [--work DIR]
#
# DATA_DIR: the folder with engine/ and bonsai/ (default: ../shared/data next to the repository).
# --quick:  a smoke run for machines without a GPU (Mesa's llvmpipe): 480x270, a 128^3 phantom,
#           fewer views and frames; its figures are llvmpipe's, not a GPU's.
# --work:   where the phantom, the analysis cache and the log go (default: build/gpu-bench/run).
# Meant to finish within 10 minutes on a machine with one NVIDIA GPU and 16 cores (most of it the
# build). Exit status 1 when a picture check fails, 2 for bad arguments or no OpenGL context.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
data="$root/../shared/data"
quick=0
work=""
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) quick=1 ;;
    --work) work="$2"; shift ;;
    -h|--help) sed -n '2,16p' "${BASH_SOURCE[0]}"; exit 0 ;;
    -*) echo "run_gpu_bench.sh: unknown option $1" >&2; exit 2 ;;
    *) data="$1" ;;
  esac
  shift
done
[ -n "$work" ] || work="$root/build/gpu-bench/run"
mkdir -p "$work"
log="$work/run_gpu_bench.log"
: >"$log"
say() { echo "$@" | tee -a "$log"; }
start=$(date +%s)

if [ ! -f "$data/engine/engine_256x256x128_uint8.nhdr" ] || [ ! -f "$data/bonsai/bonsai_256x256x256_uint8.nhdr" ]; then
  echo "run_gpu_bench.sh: $data has no engine/engine_256x256x128_uint8.nhdr or bonsai/bonsai_256x256x256_uint8.nhdr (pass the data folder)" >&2
  exit 2
fi

if [ "$quick" = 1 ]; then
  size=480x270 check=240x135 views=2 frames=3 phantom=128 software=--allow-software
else
  size=1920x1080 check=480x270 views=8 frames=20 phantom=512 software=""
fi

say "== build ($(nproc) cores)"
cd "$root"
# The release preset in a folder of its own, without the tests, fuzzers, benchmarks and viewer
# (fewer packages needed, a shorter build; build/release stays as it was).
bdir="$root/build/gpu-bench"
if ! cmake --preset release -B "$bdir" -DLHVIS_BUILD_TESTS=OFF -DLHVIS_BUILD_FUZZ=OFF -DLHVIS_BUILD_BENCH=OFF \
    -DLHVIS_BUILD_VIEWER=OFF -DLHVIS_BUILD_GL=ON >"$work/cmake.log" 2>&1; then
  tail -20 "$work/cmake.log"
  echo "run_gpu_bench.sh: cmake failed (missing packages? scripts/setup.sh installs them)" >&2
  exit 2
fi
cmake --build "$bdir" --target lhvis bench_gpu -- -j"$(nproc)" >"$work/build.log" 2>&1 || { tail -30 "$work/build.log"; exit 2; }
lhvis="$bdir/src/lhvis"
bench="$bdir/bench/gpu/bench_gpu"
say "built in $(( $(date +%s) - start )) s ($bdir)"

say "== GPU"
if command -v nvidia-smi >/dev/null 2>&1; then
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>&1 | tee -a "$log"
else
  say "nvidia-smi: not found (no NVIDIA driver on this machine)"
fi
if ! "$bench" --probe $software 2>&1 | tee -a "$log"; then
  say "no hardware GPU with OpenGL 4.5 through EGL: nothing to measure (--quick runs on llvmpipe)"
  exit 2
fi

say "== volumes"
vol512="$work/nested_${phantom}_uint16.nrrd"
if [ ! -f "$vol512" ]; then
  "$lhvis" phantom --kind nested --size "$phantom,$phantom,$phantom" --type uint16 -o "$vol512" -q
fi
say "phantom: $vol512"

export LHVIS_CACHE_DIR="$work/cache"
status=0
run() {  # name volume
  local t0
  t0=$(date +%s)
  # The analysis and clustering of --tf auto (lhvis analyze's), written once; bench_gpu reads them
  # from the cache.
  "$lhvis" analyze "$2" -o "$work/$1.analysis" --outputs classification -q --cache-dir "$LHVIS_CACHE_DIR"
  local rc=0
  "$bench" "$2" --name "$1" --size "$size" --check-size "$check" --views "$views" --frames "$frames" \
    --step 0.5 --cache "$LHVIS_CACHE_DIR" $software 2>&1 | tee -a "$log" || rc=$?
  if [ "$rc" = 2 ]; then
    say "no hardware GPU (or no OpenGL 4.5 context): nothing to measure; --quick runs on llvmpipe"
    exit 2
  fi
  [ "$rc" = 0 ] || status=1
  say "($1: $(( $(date +%s) - t0 )) s with its analysis)"
}
say "== frames (automatic LH transfer function, shading, step 0.5, $size)"
run engine "$data/engine/engine_256x256x128_uint8.nhdr"
run bonsai "$data/bonsai/bonsai_256x256x256_uint8.nhdr"
run "nested${phantom}" "$vol512"

# The same through the command line, as a user runs it (one frame written, --repeat timed).
say "== lhvis render --renderer gpu --repeat"
"$lhvis" render "$vol512" --tf auto --renderer gpu --size "$size" --step 0.5 --elevation 20 --repeat "$frames" \
  -o "$work/nested${phantom}_gpu.png" 2>&1 | tee -a "$log"

say "== done in $(( $(date +%s) - start )) s (log: $log)"
[ "$status" = 0 ] || say "a picture check FAILED (PSNR below 40 dB): see the lines above"
exit "$status"
