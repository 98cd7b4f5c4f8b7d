#!/usr/bin/env python3
"""How blurred are the scans? Three estimates of the point spread, checked where it is known.

docs/quality.md, "How sharp the real scans are". For each volume it prints three estimates of the
point spread sigma in voxels:

  info: `lhvis info --json`'s edge_widths_voxels (edge_width.hpp: forward differences across the
        strongest edges; the matched kernel's measurement), the median of the measured axes;
  lh:   from the LH values of the default analysis (the kernel of sigma 1 kept, --no-kernel-from-spread): over the voxels whose contrast H - L exceeds a
        tenth of the value range and whose value lies within a tenth of that contrast of the middle
        (L + H) / 2, sigma_e = median of (H - L) / (sqrt(2 pi) |g|), |g| per voxel; a blurred step
        of sigma s seen through the derivative kernel of sigma k has its peak |g| at
        (H - L) / (sqrt(2 pi) sqrt(s^2 + k^2)), so s = sqrt(sigma_e^2 - k^2), k = 1;
  spread: `lhvis info --json`'s point_spread_voxels (edge_width.hpp's measurePointSpread: the rule
        of info through the analysis' Gaussian of sigma 1, the kernel taken off in quadrature; what
        `lhvis analyze --kernel-from-spread` matches the kernel to); 0 where it reads thin walls.

Where the spread is known: the phantoms (`lhvis phantom --blur S --noise N`), and each real scan
blurred again by a Gaussian of sigma 1 (scipy): a right estimate moves from s to sqrt(s^2 + 1)
(so does one of the form sqrt(s^2 + b), whatever its bias b: a check of consistency only).

  PYTHONPATH=build/release/python python3 bench/quality/point_spread.py [--lhvis build/release/src/lhvis]
      [--data ../shared/data] [--out DIR] [--quick]

Isotropic scans only (the estimates above are in voxels along the gradient). Needs numpy and scipy.
"""
import argparse
import glob
import json
import math
import os
import subprocess
import sys
import tempfile

import numpy as np

try:
    import lhvis
except ImportError:
    sys.exit("point_spread.py: cannot import lhvis; set PYTHONPATH=build/release/python")


def info_spreads(exe, path):
    """info's edge widths (the median of the measured axes) and its point spread (0: not measured)."""
    j = json.loads(subprocess.run([exe, "info", "--json", path], check=True, capture_output=True, text=True).stdout)
    widths = [w for w in j.get("edge_widths_voxels", []) if isinstance(w, (int, float))]
    spread = j.get("point_spread_voxels")
    return (float(np.median(widths)) if widths else float("nan")), (float(spread) if spread is not None else 0.0)


def lh_spread(volume, kernel=1.0):
    a = lhvis.analyze(volume, sigma=kernel, kernel_from_spread=False)
    f = volume.array.astype(np.float64)
    low, high = np.asarray(a.lh[0], np.float64), np.asarray(a.lh[1], np.float64)
    g = np.asarray(a.gradient_magnitude, np.float64) * min(volume.spacing)
    contrast = high - low
    chosen = (contrast > 0.1 * (f.max() - f.min())) & (np.abs(f - (low + high) / 2) < 0.1 * contrast) & (g > 0)
    if chosen.sum() < 20:
        return float("nan")
    sigma_e = float(np.median(contrast[chosen] / (math.sqrt(2 * math.pi) * g[chosen])))
    return math.sqrt(max(sigma_e * sigma_e - kernel * kernel, 0.0))


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.normpath(os.path.join(here, "..", ".."))
    ap = argparse.ArgumentParser()
    ap.add_argument("--lhvis", default=os.path.join(root, "build", "release", "src", "lhvis"))
    ap.add_argument("--data", default=os.path.join(root, "..", "shared", "data"))
    ap.add_argument("--out", default=None, help="folder for the phantoms and blurred scans (a temporary one)")
    ap.add_argument("--quick", action="store_true",
                    help="one phantom at a spread of 1, no real scans; exits 1 where an estimate is off by more than 0.2 "
                         "(the smoke test)")
    args = ap.parse_args()
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        return run(args, args.out)
    with tempfile.TemporaryDirectory(prefix="lhvis_spread_") as out:
        return run(args, out)


def run(args, out):
    worst = 0.0

    print("| phantom | noise | true spread | info | lh | spread |")
    print("|---|---|---|---|---|---|")
    kinds = ["nested"] if args.quick else ["nested", "five", "junction", "container"]
    blurs = [1.0] if args.quick else [0.5, 0.75, 1.0, 1.5, 2.0]
    noises = [0.015] if args.quick else [0.015, 0.03, 0.06]
    for kind in kinds:
        for noise in noises:
            for blur in blurs:
                path = os.path.join(out, f"{kind}_{blur}_{noise}.nrrd")
                subprocess.run([args.lhvis, "phantom", "--kind", kind, "--blur", str(blur), "--noise", str(noise), "-q",
                                "-o", path], check=True)
                v = lhvis.read(path)
                (s_info, s_spread), s_lh = info_spreads(args.lhvis, path), lh_spread(v)
                worst = max(worst, abs(s_info - blur), abs(s_lh - blur), abs(s_spread - blur))
                print(f"| {kind} | {noise} | {blur} | {s_info:.2f} | {s_lh:.2f} | {s_spread:.2f} |", flush=True)
    if args.quick:
        if not worst <= 0.2:
            print(f"point_spread.py: an estimate is {worst:.2f} from the phantom's spread", file=sys.stderr)
            return 1
        return 0
    from scipy.ndimage import gaussian_filter

    if not os.path.isdir(args.data):
        print(f"point_spread.py: no real scans at {args.data}; skipped", file=sys.stderr)
        return 0
    scans = [("tooth", "tooth/tooth.nrrd"), ("engine", "engine/*.nhdr"), ("bonsai", "bonsai/*.nhdr"),
             ("aneurism", "aneurism/*.nhdr"), ("flair_mri", "flair_mri/FLAIR.nrrd"),
             ("chris_t1_mri", "chris_t1_mri/chris_t1.nii.gz")]
    print()
    print("| scan | info | lh | spread | info, blurred by 1 | lh, blurred by 1 | spread, blurred by 1 |")
    print("|---|---|---|---|---|---|---|")
    for name, pattern in scans:
        found = sorted(glob.glob(os.path.join(args.data, pattern)))
        if not found:
            print(f"point_spread.py: {name} not found under {args.data}; skipped", file=sys.stderr)
            continue
        v = lhvis.read(found[0])
        (s_info, s_spread), s_lh = info_spreads(args.lhvis, found[0]), lh_spread(v)
        blurred = gaussian_filter(v.array.astype(np.float32), 1.0, mode="nearest")
        path = os.path.join(out, f"{name}_blurred.nrrd")
        lhvis.write(path, np.ascontiguousarray(blurred), spacing=v.spacing)
        b = lhvis.read(path)
        (b_info, b_spread), b_lh = info_spreads(args.lhvis, path), lh_spread(b)
        print(f"| {name} | {s_info:.2f} | {s_lh:.2f} | {s_spread:.2f} | {b_info:.2f} | {b_lh:.2f} | {b_spread:.2f} |",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
