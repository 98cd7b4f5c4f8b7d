#!/usr/bin/env bash
# The fuzzing campaign (docs/reliability.md, "Fuzzing"): runs each libFuzzer harness of the fuzz
# preset for SECONDS seconds, STREAMS harnesses at a time, at nice 19, on a working corpus seeded by
# fuzz/make_seeds.sh. libFuzzer runs in fork mode (-fork=1) and goes on past crashes, timeouts and
# out-of-memory inputs, so that one run finds more than its first crash; every crashing input lands
# in OUT/crashes/<harness>/, each harness' log in OUT/logs/<harness>.log, the grown corpus in
# OUT/corpus/<harness>/. Leak checking is off (ASAN_OPTIONS=detect_leaks=0: the fork mode's jobs ignore -detect_leaks=0): ITK's NRRD reader leaks on its
# error paths (fuzz/known_leaks/), which would end every run within seconds.
#
#   cmake --preset fuzz && ninja -C build/fuzz
#   fuzz/run_fuzz.sh [SECONDS=360] [OUT=build/fuzz/campaign] [STREAMS=2] [HARNESS...]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
seconds=${1:-360}
out=${2:-$root/build/fuzz/campaign}
mkdir -p "$out" && out=$(cd "$out" && pwd)
streams=${3:-2}
shift $(( $# < 3 ? $# : 3 ))
harnesses=("$@")
[ ${#harnesses[@]} -gt 0 ] || harnesses=(nrrd nrrd_detached metaimage nifti dicom_file dicom_folder raw_spec tf_json paraview_preset view_script)
bin=$root/build/fuzz/fuzz
[ -x "$bin/fuzz_nrrd" ] || { echo "build the fuzz preset first: cmake --preset fuzz && ninja -C build/fuzz" >&2; exit 2; }
[ -x "$root/build/release/src/lhvis" ] || { echo "make_seeds.sh needs build/release/src/lhvis" >&2; exit 2; }

mkdir -p "$out/logs" "$out/crashes" "$out/corpus"
[ -d "$out/seeds" ] || "$here/make_seeds.sh" "$root/build/release/src/lhvis" "$out/seeds"

run_one() {
  local h=$1
  mkdir -p "$out/corpus/$h" "$out/crashes/$h"
  cp -n "$out/seeds/$h"/* "$out/corpus/$h/" 2>/dev/null || true
  echo "$(date -u +%FT%TZ) start $h ${seconds}s" >>"$out/logs/campaign.log"
  # -close_fd_mask=3: ITK and GDCM warn on stdout/stderr for nearly every bad input.
  (cd "$out/crashes/$h" && ASAN_OPTIONS=detect_leaks=0 nice -n 19 "$bin/fuzz_$h" -fork=1 -ignore_crashes=1 -ignore_timeouts=1 -ignore_ooms=1 \
     -rss_limit_mb=2048 -timeout=10 -max_len=16384 -detect_leaks=0 -max_total_time="$seconds" -close_fd_mask=3 \
     -artifact_prefix="$out/crashes/$h/" "$out/corpus/$h" >"$out/logs/$h.log" 2>&1) || true
  echo "$(date -u +%FT%TZ) end $h" >>"$out/logs/campaign.log"
}

# STREAMS harnesses at a time.
i=0
for h in "${harnesses[@]}"; do
  run_one "$h" &
  i=$((i + 1))
  if [ $((i % streams)) -eq 0 ]; then wait; fi
done
wait

# The last stats line of each run: executions, coverage, features, corpus, crashes.
for h in "${harnesses[@]}"; do
  last=$(grep -E '^#[0-9]+' "$out/logs/$h.log" | tail -1 || true)
  crashes=$(find "$out/crashes/$h" -maxdepth 1 -type f -name 'crash-*' | wc -l)
  echo "$h | $last | crash files: $crashes"
done | tee "$out/summary.txt"
