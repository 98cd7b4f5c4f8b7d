#!/usr/bin/env bash
# The README's first command: installs the packages, builds lhvis, and runs the main job on the
# built-in phantom (nested spheres of air, tissue and bone, blurred like a scanner, with noise):
# analysis (LH values, histograms, mean shift clusters, labels, transfer function) and a picture.
# Everything lands in out/demo/.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/build.sh
lhvis=build/release/src/lhvis
out=out/demo
mkdir -p "$out"
"$lhvis" phantom --kind nested --size 96 -o "$out/phantom.nrrd"
"$lhvis" info "$out/phantom.nrrd" --bins 16
"$lhvis" analyze "$out/phantom.nrrd" -o "$out/analysis" --cache-dir "$out/cache"
# The same analysis again (from the cache), its automatic LH transfer function, a ray-cast picture.
"$lhvis" render "$out/phantom.nrrd" --tf auto --cache-dir "$out/cache" --azimuth 30 --elevation 20 -o "$out/phantom.png"
echo "picture: $out/phantom.png"
echo "analysis: $out/analysis (lh_clusters.png, labels.seg.nrrd for 3D Slicer, clusters.json, tf.json, report.json)"
