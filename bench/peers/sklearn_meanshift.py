#!/usr/bin/python3
"""scikit-learn's MeanShift (flat kernel, bin_seeding=True) on LH points, for bench_clustering.

usage: sklearn_meanshift.py POINTS.f32 BANDWIDTH [N_JOBS]
POINTS.f32 holds (L, H) float32 pairs in intensity units; BANDWIDTH is in the same units.
Prints one JSON object: seconds, number of points, cluster centres.
"""
import json, sys, time
import numpy as np
from sklearn.cluster import MeanShift

pts = np.fromfile(sys.argv[1], dtype=np.float32).reshape(-1, 2).astype(np.float64)
bw = float(sys.argv[2])
jobs = int(sys.argv[3]) if len(sys.argv) > 3 else 1
t = time.perf_counter()
ms = MeanShift(bandwidth=bw, bin_seeding=True, n_jobs=jobs).fit(pts)
dt = time.perf_counter() - t
print(json.dumps({"seconds": dt, "points": int(pts.shape[0]), "centers": ms.cluster_centers_.tolist()}))
