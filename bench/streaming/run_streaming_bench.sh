#!/usr/bin/env bash
# The streaming and MPI benchmark of issue 15 (docs/performance.md, "Beyond one machine's memory"):
#
#   1. bonsai (256^3) in core and in slabs under a small limit: the cost of the halos per voxel;
#   2. the 2048^3 uint16 nested phantom (16 GiB, streamed to disk by `lhvis phantom -o big.nhdr`)
#      analysed under --memory-limit 4G, classification outputs only: wall time, peak memory,
#      seconds and peak per pass (report.json), throughput against bonsai in core;
#   3. MPI: the same 512^3 phantom analysed by 1 and by 2 ranks of one thread each, and by one
#      process of two threads, with the same slabs: the ranks' scaling on this machine.
#
#   bench/streaming/run_streaming_bench.sh [--data DIR] [--work DIR] [--size N] [--skip-big]
#
# --data: the folder with bonsai/ (default ../shared/data); --work: where the phantoms and the
# outputs go (default build/streaming-bench; the big phantom needs 16 GiB there, its bins 16 GiB
# more while it runs); --size: the big phantom's side (default 2048); --skip-big: parts 1 and 3.
# Prints a markdown table per part; the raw reports stay in the work folder.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
data="$root/../shared/data"
work="$root/build/streaming-bench"
size=2048
big=1
while [ $# -gt 0 ]; do
  case "$1" in
    --data) data="$2"; shift ;;
    --work) work="$2"; shift ;;
    --size) size="$2"; shift ;;
    --skip-big) big=0 ;;
    -h|--help) sed -n '2,17p' "${BASH_SOURCE[0]}"; exit 0 ;;
    *) echo "run_streaming_bench.sh: unknown option $1" >&2; exit 2 ;;
  esac
  shift
done
lhvis="$root/build/release/src/lhvis"
[ -x "$lhvis" ] || { cmake --preset release >/dev/null && ninja -C "$root/build/release" src/lhvis; }
mkdir -p "$work"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1

# Runs lhvis analyze with /usr/bin/time; prints "wall_s peak_mib".
timed() {
  local log="$1"; shift
  /usr/bin/time -f "%e %M" -o "$log.time" "$@" >"$log" 2>&1
  awk '{ printf "%s %.0f\n", $1, $2 / 1024 }' "$log.time"
}

summary() {  # report.json -> "voxels lh_s total_s"
  /usr/bin/python3 - "$1" <<'EOF'
import json, sys
r = json.load(open(sys.argv[1]))
d = r["input"]["dims"]
t = r["timings_s"]
c = dict(separators=(",", ":"))
s = r.get("streaming", {})
print(d[0] * d[1] * d[2], round(t.get("lh", 0), 2), json.dumps({k: round(v, 2) for k, v in t.items() if k != "write_files"}, **c),
      json.dumps({k: round(v) for k, v in r["peak_resident_mib"].items()}, **c), s.get("slabs", 1), s.get("bands", 1),
      round(s.get("window_overhead", 1), 2))
EOF
}

bonsai="$data/bonsai/bonsai_256x256x256_uint8.nhdr"
echo "## 1. bonsai: in core and in slabs"
echo
echo "| run | wall s | peak MiB | ns per voxel | slabs x bands | window overhead | passes (s) |"
echo "|---|---|---|---|---|---|---|"
for run in core slabs; do
  args=(analyze "$bonsai" -o "$work/bonsai-$run" --outputs classification --no-cache -q)
  [ "$run" = slabs ] && args+=(--memory-limit 300M)
  read -r wall peak < <(timed "$work/bonsai-$run.log" "$lhvis" "${args[@]}")
  read -r voxels lh timings peaks slabs bands overhead < <(summary "$work/bonsai-$run/report.json")
  ns=$(/usr/bin/python3 -c "print(round($wall / $voxels * 1e9, 1))")
  echo "| $run | $wall | $peak | $ns | $slabs x $bands | $overhead | \`$timings\` |"
  [ "$run" = core ] && core_ns="$ns"
done
echo

if [ "$big" = 1 ]; then
  phantom="$work/big$size.nhdr"
  if [ ! -f "$phantom" ]; then
    read -r wall peak < <(timed "$work/phantom.log" "$lhvis" phantom --kind nested --size "$size" --type uint16 --noise 0.03 -o "$phantom" -q)
    echo "phantom $size^3 uint16 written in $wall s (peak $peak MiB)"
  fi
  echo "## 2. the ${size}^3 uint16 phantom under --memory-limit 4G (classification outputs)"
  echo
  read -r wall peak < <(timed "$work/big.log" "$lhvis" analyze "$phantom" -o "$work/big-out" --outputs classification --no-cache \
    --memory-limit 4G -q)
  read -r voxels lh timings peaks slabs bands overhead < <(summary "$work/big-out/report.json")
  ns=$(/usr/bin/python3 -c "print(round($wall / $voxels * 1e9, 1))")
  echo "| wall s | peak MiB (whole process) | ns per voxel | vs bonsai in core | slabs x bands | window overhead |"
  echo "|---|---|---|---|---|---|"
  echo "| $wall | $peak | $ns | $(/usr/bin/python3 -c "print(round($ns / $core_ns, 2))")x | $slabs x $bands | $overhead |"
  echo
  echo "passes (s): \`$timings\`"
  echo
  echo "peak per pass (MiB): \`$peaks\`"
  echo
fi

echo "## 3. MPI ranks on this machine: a 512^3 uint16 phantom, the same 16 slabs"
echo
mid="$work/mid512.nhdr"
[ -f "$mid" ] || "$lhvis" phantom --kind nested --size 512 --type uint16 --noise 0.03 -o "$mid" -q
echo "| run | wall s | LH pass s | speed-up |"
echo "|---|---|---|---|"
base=""
for run in "1 rank, 1 thread" "2 ranks, 1 thread each" "1 process, 2 threads"; do
  case "$run" in
    "1 rank"*) cmd=(mpirun -np 1 "$lhvis" analyze "$mid" --threads 1) ;;
    "2 ranks"*) cmd=(mpirun -np 2 "$lhvis" analyze "$mid" --threads 1) ;;
    *) cmd=("$lhvis" analyze "$mid" --threads 2) ;;
  esac
  out="$work/mid-$(echo "$run" | tr -dc 'a-z0-9')"
  read -r wall peak < <(timed "$out.log" "${cmd[@]}" -o "$out" --outputs classification --no-cache -q --slab-slices 32)
  read -r voxels lh timings peaks slabs bands overhead < <(summary "$out/report.json")
  [ -z "$base" ] && base="$wall"
  echo "| $run | $wall | $lh | $(/usr/bin/python3 -c "print(round($base / $wall, 2))")x |"
done
