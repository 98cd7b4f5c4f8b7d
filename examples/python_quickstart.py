#!/usr/bin/env python3
"""lhvis from Python, step by step: read a scan, analyse it, cluster its LH histogram, look at the
clusters, click a voxel, render the automatic transfer function and save the labels.

    PYTHONPATH=build/release/python /usr/bin/python3 examples/python_quickstart.py [SCAN] [OUT_DIR]

SCAN defaults to the tooth CT in ../shared/data (a phantom made by lhvis when that is absent);
OUT_DIR to out/python_quickstart. Writes labels.nrrd (3D Slicer opens it), quickstart.png (the LH
histogram with the clusters next to the rendered picture) and, when matplotlib is installed,
quickstart_plot.png with axes. Each step is a cell you can paste into a notebook.
"""
import os
import pathlib
import sys
import time

import numpy as np

import lhvis

repo = pathlib.Path(__file__).resolve().parents[1]
data = pathlib.Path(os.environ.get("LHVIS_DATA_DIR", repo.parent / "shared" / "data"))
scan = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 and sys.argv[1] else data / "tooth" / "tooth.nrrd"
out = pathlib.Path(sys.argv[2]) if len(sys.argv) > 2 else repo / "out" / "python_quickstart"
out.mkdir(parents=True, exist_ok=True)

# %% 1. Read a scan (NRRD, MetaImage, NIfTI, a DICOM folder, raw), or make a phantom.
if scan.exists():
    volume = lhvis.read(scan)
else:
    print(f"{scan} not found: using lhvis' nested-spheres phantom instead")
    volume = lhvis.phantom("nested", size=96)
voxels = volume.array  # a read-only numpy view (z, y, x) of the volume's memory: no copy
print(volume, "| value range", volume.range, "| numpy", voxels.shape, voxels.dtype)


# %% 2. Analyse: derivatives, LH values, LH histograms. The GIL is released; Ctrl-C cancels.
def progress(stage, done, total):
    if total and done == total:
        print(f"  {stage:<12} done")


t0 = time.perf_counter()
analysis = lhvis.analyze(volume, progress=progress)
print(f"analysed in {time.perf_counter() - t0:.2f} s;", {k: round(v, 3) for k, v in analysis.timings.items()})
low, high = analysis.lh  # F_L and F_H per voxel, float32 (z, y, x) views
print(f"LH histogram {analysis.histogram.shape}, {np.count_nonzero(low != high)} voxels off the diagonal")

# %% 3. Cluster the LH histogram with mean shift (milliseconds; never traces again).
classification = analysis.cluster(bandwidth=0.2)
for c in classification.clusters:
    print(f"  cluster {c['id']}: {c['name']:<20} {c['kind']:<9} {c['voxels']:>9} voxels  colour {c['color']}")
labels = classification.labels  # uint16 (z, y, x), 0: no cluster

# %% 4. The one click: which cluster is the voxel in the middle of the volume?
z, y, x = (s // 2 for s in voxels.shape)
click = classification.classify_voxel(x, y, z)
print(f"voxel ({x}, {y}, {z}): value {click['value']:.0f}, L {click['low']:.1f}, H {click['high']:.1f} -> {click['name']}")

# %% 5. Render with the automatic LH transfer function (as `lhvis render --tf auto`).
image = lhvis.render(classification, width=256, height=256, azimuth=60, elevation=10, zoom=1.2)  # (h, w, 4) uint8

# %% 6. Save the labels with the volume's geometry, for 3D Slicer or the rest of your pipeline.
lhvis.write(out / "labels.nrrd", labels, spacing=volume.spacing, origin=volume.origin, direction=volume.direction)


# %% 7. A picture: the clustered LH histogram (log counts, each cluster in its colour; F_L to the
# right, F_H up) next to the rendering.
def histogram_picture(c, side):
    counts = c.histogram.astype(np.float64)
    shade = np.log1p(counts) / max(np.log1p(counts).max(), 1e-9)
    colours = np.zeros(counts.shape + (3,))
    for k in c.clusters:
        colours[c.bin_cluster == k["id"]] = np.array(k["color"]) / 255
    rgb = np.where(counts[..., None] > 0, colours * (0.3 + 0.7 * shade[..., None]), 0.08)
    rgb = rgb[::-1]  # row 0 at the top: the highest F_H
    scale = max(1, side // rgb.shape[0])
    rgb = np.kron(rgb, np.ones((scale, scale, 1)))  # nearest-neighbour enlargement
    return (rgb * 255).round().astype(np.uint8)


hist = histogram_picture(classification, image.shape[0])
h = max(hist.shape[0], image.shape[0])
canvas = np.zeros((h, hist.shape[1] + 8 + image.shape[1], 3), np.uint8)
canvas[:hist.shape[0], :hist.shape[1]] = hist
alpha = image[..., 3:4] / 255.0
canvas[:image.shape[0], hist.shape[1] + 8:] = (image[..., :3] * alpha).round().astype(np.uint8)  # over black
lhvis.write_png(out / "quickstart.png", canvas)
print("wrote", out / "labels.nrrd", "and", out / "quickstart.png")

try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    print("(matplotlib is not installed: no quickstart_plot.png)")
else:
    lo, hi = classification.histogram_range
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 5))
    ax1.imshow(hist, extent=(lo, hi, lo, hi))
    ax1.set(xlabel="F_L", ylabel="F_H", title="LH histogram and clusters")
    ax2.imshow(image)
    ax2.set_axis_off()
    fig.tight_layout()
    fig.savefig(out / "quickstart_plot.png", dpi=100)
    print("wrote", out / "quickstart_plot.png")
